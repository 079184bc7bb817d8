// policy/kernels/pointwise.h: the vectorised tanh against a double reference over the range the
// layers see and beyond, NaN and infinities, saturating where the correctly rounded tanh does (so
// that the backward 1 - y^2 keeps its gradient), and the same value giving the same result
// wherever it sits in the array (the tail included).
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <vector>

#include "policy/kernels/pointwise.h"

using anymorph::policy::tanh_array;

TEST_CASE("float tanh matches a double reference to a few ulp, with NaN and infinities") {
  std::vector<float> x;
  for (int i = -300000; i <= 300000; ++i) x.push_back(static_cast<float>(i) * 1e-4f);
  for (float v : {1e-8f, -1e-8f, 4e-4f, 7.9f, 9.f, 1e30f, -1e30f}) x.push_back(v);
  std::vector<float> y(x.size());
  tanh_array(y.data(), x.data(), x.size());
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double want = std::tanh(double(x[i]));
    INFO("x " << x[i] << " got " << y[i] << " want " << want);
    REQUIRE(std::abs(y[i] - want) <= 4e-7 * std::abs(want) + 1e-45);
  }
  const float inf = std::numeric_limits<float>::infinity();
  std::vector<float> odd{inf, -inf, std::numeric_limits<float>::quiet_NaN(), -0.f};
  tanh_array(odd.data(), odd.data(), odd.size());  // in place
  CHECK(odd[0] == 1.f);
  CHECK(odd[1] == -1.f);
  CHECK(std::isnan(odd[2]));  // a NaN reaches the loss, where training stops on it
  CHECK(std::signbit(odd[3]));
}

TEST_CASE(
    "float tanh near saturation is within an ulp of the rounded tanh and reaches 1 only where it "
    "does") {
  std::vector<float> x;
  for (int i = 0; i <= 110000; ++i) x.push_back(4.f + static_cast<float>(i) * 1e-4f);  // 4 .. 15
  const std::size_t n = x.size();
  for (std::size_t i = 0; i < n; ++i) x.push_back(-x[i]);
  std::vector<float> y(x.size());
  tanh_array(y.data(), x.data(), x.size());
  for (std::size_t i = 0; i < x.size(); ++i) {
    const float want = static_cast<float>(std::tanh(double(x[i])));
    const float ulp = std::abs(std::nextafter(want, 0.f) - want);
    INFO("x " << x[i] << " got " << y[i] << " want " << want);
    REQUIRE(std::abs(y[i] - want) <= ulp);
    REQUIRE((std::abs(y[i]) == 1.f) == (std::abs(want) == 1.f));
  }
  // Between 8 and 9 a saturated unit still has a gradient, as in PyTorch's float tanh.
  std::vector<float> v{8.f, 8.5f, 9.f, -8.7f}, t(v.size());
  tanh_array(t.data(), v.data(), v.size());
  for (std::size_t i = 0; i < v.size(); ++i) {
    INFO("x " << v[i]);
    CHECK(1.f - t[i] * t[i] > 0.f);
  }
}

TEST_CASE("tanh of a value does not depend on its place in the array") {
  for (std::size_t n : {1u, 5u, 16u, 17u, 33u}) {
    std::vector<float> x(n);
    for (std::size_t i = 0; i < n; ++i) x[i] = 0.37f * static_cast<float>(i) - 2.f;
    std::vector<float> all(n);
    tanh_array(all.data(), x.data(), n);
    for (std::size_t i = 0; i < n; ++i) {
      float one = 0;
      tanh_array(&one, &x[i], 1);
      INFO("n " << n << " i " << i);
      CHECK(one == all[i]);
    }
  }
  std::vector<double> xd{-3.0, 0.5, 2.0}, yd(3);
  tanh_array(yd.data(), xd.data(), xd.size());
  for (int i = 0; i < 3; ++i) CHECK(std::abs(yd[i] - std::tanh(xd[i])) <= 1e-15);
}
