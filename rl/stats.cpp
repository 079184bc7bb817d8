#include "rl/stats.h"

#include <cmath>
#include <cstdio>

namespace anymorph::rl {

double t_quantile_975(int dof) {
  // Table for small samples (10 evaluation episodes is the common case); normal beyond 30.
  static constexpr double t[] = {0,     12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365,
                                 2.306, 2.262,  2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
                                 2.120, 2.110,  2.101, 2.093, 2.086, 2.080, 2.074, 2.069,
                                 2.064, 2.060,  2.056, 2.052, 2.048, 2.045, 2.042};
  if (dof <= 0) return 0;
  if (dof <= 30) return t[dof];
  return 1.959964 + 2.4 / dof;  // within 0.003 of the exact quantile for dof > 30
}

MeanCI mean_ci95(std::span<const double> xs) {
  MeanCI r;
  r.n = int(xs.size());
  if (xs.empty()) return r;
  double s = 0;
  for (double x : xs) s += x;
  r.mean = s / r.n;
  if (r.n < 2) return r;
  double v = 0;
  for (double x : xs) v += (x - r.mean) * (x - r.mean);
  const double sd = std::sqrt(v / (r.n - 1));
  r.half_width = t_quantile_975(r.n - 1) * sd / std::sqrt(double(r.n));
  return r;
}

std::string format_mean_ci(const MeanCI& m) {
  char buf[64];
  if (m.n >= 2)
    std::snprintf(buf, sizeof buf, "%.1f ± %.1f", m.mean, m.half_width);
  else if (m.n == 1)
    std::snprintf(buf, sizeof buf, "%.1f", m.mean);
  else
    return "-";
  return buf;
}

}  // namespace anymorph::rl
