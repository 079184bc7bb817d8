// policy/kernels/softmax.h: the float softmax (AVX-512 exp where compiled for it) against a double
// reference on row lengths with and without a tail, scores up to +-80, and rows whose smallest
// weights underflow.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <vector>

#include "policy/kernels/softmax.h"

using anymorph::policy::softmax_rows;

TEST_CASE("float softmax matches a double reference to a few ulp, rows sum to 1") {
  std::mt19937_64 g(5);
  for (int C : {1, 5, 16, 17, 31, 133, 300})
    for (double scale : {0.1, 3.0, 40.0}) {
      const int R = 7;
      std::normal_distribution<double> nd(0.0, scale);
      std::vector<float> x(static_cast<std::size_t>(R) * C);
      for (float& v : x) v = static_cast<float>(nd(g));
      std::vector<float> y = x;
      softmax_rows(y.data(), R, C);
      for (int r = 0; r < R; ++r) {
        double m = -INFINITY, z = 0, sum = 0;
        for (int c = 0; c < C; ++c) m = std::max(m, double(x[r * C + c]));
        for (int c = 0; c < C; ++c) z += std::exp(double(x[r * C + c]) - m);
        for (int c = 0; c < C; ++c) {
          const double want = std::exp(double(x[r * C + c]) - m) / z;
          const double got = y[r * C + c];
          INFO("C " << C << " scale " << scale << " row " << r << " col " << c << " got " << got
                    << " want " << want);
          // Relative to the weight, plus what float's rounding of (x - max) itself costs (a few
          // ulp of the argument become a relative error of the exponential); absolute below
          // float's normal range.
          const double arg = std::abs(double(x[r * C + c]) - m);
          REQUIRE(std::abs(got - want) <= (1e-6 + 1.2e-7 * arg) * want + 1e-37);
          sum += got;
        }
        REQUIRE(std::abs(sum - 1.0) < 1e-5);
      }
    }
}

TEST_CASE("softmax weights far below the row maximum vanish, and stay finite") {
  std::vector<float> x = {0.f, -200.f, -1000.f, 5.f, -90.f};
  softmax_rows(x.data(), 1, 5);
  CHECK(x[3] == Approx(1 / (1 + std::exp(-5.0))).epsilon(1e-6));
  // e^-205 is below float's range: the AVX-512 exp gives 0, Eigen's (portable builds) clamps its
  // argument and gives ~1e-38; either is a weight of nothing.
  for (int i : {1, 2, 4}) {
    CHECK(std::isfinite(x[i]));
    CHECK(x[i] >= 0.f);
    CHECK(x[i] < 1e-37f);
  }
  CHECK(x[0] == Approx(std::exp(-5.0) / (1 + std::exp(-5.0))).epsilon(1e-5));
}
