// Summary statistics for evaluation tables: mean and a 95% confidence interval from Student's t.
#pragma once

#include <span>
#include <string>

namespace anymorph::rl {

struct MeanCI {
  double mean = 0;
  double half_width = 0;  // 95% CI is mean +- half_width; 0 for fewer than two samples
  int n = 0;
};

MeanCI mean_ci95(std::span<const double> xs);

// "m ± h" with one decimal, "m" for one sample, "-" for none: the tables' cell format.
std::string format_mean_ci(const MeanCI& m);

// Two-sided 97.5% quantile of Student's t with `dof` degrees of freedom.
double t_quantile_975(int dof);

}  // namespace anymorph::rl
