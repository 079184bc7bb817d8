// Central finite differences in double against analytic gradients.
#pragma once
#include <omp.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <functional>
#include <map>
#include <random>
#include <span>
#include <string>
#include <vector>

namespace anymorph::policy::test {

inline std::vector<double> randn(std::size_t n, std::mt19937_64& g, double scale = 1.0) {
  std::normal_distribution<double> nd(0.0, scale);
  std::vector<double> v(n);
  for (auto& x : v) x = nd(g);
  return v;
}

// Step h: phi's top frequency (1000) needs h ~ 1e-7 to keep the O((k h)^2) truncation small.
// For up to max_coords coordinates i of x (evenly spread), compares analytic[i] with
// (loss(x + h e_i) - loss(x - h e_i)) / 2h. Fails with the worst coordinate named.
inline void check_gradient(const std::string& what, std::vector<double>& x,
                           const std::vector<double>& analytic, const std::function<double()>& loss,
                           double tol = 1e-6, std::size_t max_coords = 300, double h = 1e-5) {
  REQUIRE(x.size() == analytic.size());
  const std::size_t stride = std::max<std::size_t>(1, x.size() / max_coords);
  double worst = 0;
  std::size_t worst_i = 0;
  double scale = 1e-3;
  for (double a : analytic) scale = std::max(scale, std::abs(a));
  for (std::size_t i = 0; i < x.size(); i += stride) {
    const double x0 = x[i];
    x[i] = x0 + h;
    const double lp = loss();
    x[i] = x0 - h;
    const double lm = loss();
    x[i] = x0;
    const double fd = (lp - lm) / (2 * h);
    // error relative to the gradient's overall scale: FD noise is absolute, not per-coordinate
    const double err = std::abs(fd - analytic[i]) / scale;
    if (err > worst) {
      worst = err;
      worst_i = i;
    }
  }
  INFO(what << ": worst relative error " << worst << " at coordinate " << worst_i);
  CHECK(worst < tol);
}

inline double dot(std::span<const double> a, std::span<const double> b) {
  double s = 0;
  for (std::size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}

inline double max_abs_diff(const std::vector<double>& a, const std::vector<double>& b) {
  REQUIRE(a.size() == b.size());
  double m = 0;
  for (std::size_t i = 0; i < a.size(); ++i) m = std::max(m, std::abs(a[i] - b[i]));
  return m;
}

// One run's results by name (outputs, parameter gradients, input gradients, ...).
using NamedResults = std::map<std::string, std::vector<double>>;

// run(threads) on 1, 2, 2 again and 3 OpenMP threads (the setting is restored afterwards): the
// two 2-thread runs must agree bit for bit, and 2 and 3 threads must agree with 1 to 1e-12.
inline void check_thread_slicing(const std::function<NamedResults(int)>& run) {
  const int saved = omp_get_max_threads();
  auto at = [&](int threads) {
    omp_set_num_threads(threads);
    return run(threads);
  };
  const NamedResults one = at(1), two = at(2), two_again = at(2), three = at(3);
  omp_set_num_threads(saved);
  for (const auto& [name, ref] : one) {
    INFO(name);
    CHECK(two.at(name) == two_again.at(name));  // bit-identical for a given thread count
    CHECK(max_abs_diff(two.at(name), ref) < 1e-12);
    CHECK(max_abs_diff(three.at(name), ref) < 1e-12);
  }
}

}  // namespace anymorph::policy::test
