// Adam, clip_grad_norm and Polyak averaging against PyTorch's formulas, evaluated by hand.
#include <omp.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <vector>

#include "policy/nn/optim.h"

using namespace anymorph::policy;

TEST_CASE("Adam follows torch.optim.Adam step by step", "[optim]") {
  const AdamConfig cfg{1e-2, 0.9, 0.999, 1e-8, 0.1};
  std::vector<double> p = {1.0, -2.0, 0.5}, g(3);
  Adam<double> opt(p.size(), cfg);
  // reference: PyTorch 1.13 _single_tensor_adam written out
  std::vector<double> rp = p, m(3, 0.0), v(3, 0.0);
  const std::vector<std::vector<double>> grads = {
      {0.3, -1.0, 2.0}, {0.1, 0.4, -3.0}, {-0.5, 0.0, 1.0}};
  for (int t = 1; t <= 3; ++t) {
    g = grads[t - 1];
    for (int i = 0; i < 3; ++i) {
      const double gi = g[i] + cfg.weight_decay * rp[i];
      m[i] = m[i] * 0.9 + 0.1 * gi;
      v[i] = v[i] * 0.999 + 0.001 * gi * gi;
      const double bc1 = 1 - std::pow(0.9, t), bc2 = 1 - std::pow(0.999, t);
      rp[i] -= cfg.lr / bc1 * m[i] / (std::sqrt(v[i]) / std::sqrt(bc2) + cfg.eps);
    }
    opt.step({{std::span<double>(p), std::span<const double>(g)}});
    for (int i = 0; i < 3; ++i) CHECK(p[i] == Approx(rp[i]).epsilon(1e-14));
  }
  CHECK(opt.steps() == 3);
}

TEST_CASE("Adam's first step moves each parameter by lr against its gradient", "[optim]") {
  std::vector<float> p = {0.f, 1.f}, g = {4.f, -1e-3f};
  Adam<float> opt(2, AdamConfig{5e-5});
  opt.step({{std::span<float>(p), std::span<const float>(g)}});
  CHECK(p[0] == Approx(-5e-5).epsilon(1e-5));
  CHECK(p[1] == Approx(1.0 + 5e-5 * (1e-3 / (1e-3 + 1e-8))).epsilon(1e-7));
  // one group across two buffers: sizes are checked
  std::vector<float> q(3), gq(3);
  CHECK_THROWS_WITH(opt.step({{std::span<float>(q), std::span<const float>(gq)}}),
                    Catch::Contains("built for 2"));
}

TEST_CASE("clip_grad_norm scales the whole group like torch.nn.utils.clip_grad_norm_", "[optim]") {
  std::vector<double> a = {3.0, 4.0}, b = {12.0};
  const double total = clip_grad_norm<double>({std::span<double>(a), std::span<double>(b)}, 1.3);
  CHECK(total == Approx(13.0).epsilon(1e-15));
  const double coef = 1.3 / (13.0 + 1e-6);
  CHECK(a[0] == Approx(3.0 * coef).epsilon(1e-15));
  CHECK(b[0] == Approx(12.0 * coef).epsilon(1e-15));
  // the clipped norm is max_norm up to the 1e-6 eps
  CHECK(std::sqrt(a[0] * a[0] + a[1] * a[1] + b[0] * b[0]) == Approx(1.3 * 13.0 / (13.0 + 1e-6)));
  // below the limit: untouched
  std::vector<double> c = {0.03, 0.04};
  CHECK(clip_grad_norm<double>({std::span<double>(c)}, 0.1) == Approx(0.05));
  CHECK(c[0] == 0.03);
}

TEST_CASE("Polyak averaging moves the target by tau towards the source", "[optim]") {
  std::vector<float> t = {1.f, -1.f}, s = {3.f, 1.f};
  polyak_update<float>(t, s, 0.25);
  CHECK(t[0] == Approx(1.5f));
  CHECK(t[1] == Approx(-0.5f));
  for (int i = 0; i < 400; ++i) polyak_update<float>(t, s, 0.046);
  CHECK(t[0] == Approx(3.f).margin(1e-6));
  std::vector<float> wrong(3);
  CHECK_THROWS(polyak_update<float>(wrong, s, 0.1));
}

TEST_CASE("Adam restored from its saved moments continues identically", "[optim]") {
  std::vector<double> p = {0.5, -0.25}, g = {0.2, -0.7};
  Adam<double> a(2, AdamConfig{1e-2});
  a.step({{std::span<double>(p), std::span<const double>(g)}});
  std::vector<double> q = p;
  Adam<double> b(2, AdamConfig{1e-2});
  std::copy(a.exp_avg().begin(), a.exp_avg().end(), b.exp_avg_mut().begin());
  std::copy(a.exp_avg_sq().begin(), a.exp_avg_sq().end(), b.exp_avg_sq_mut().begin());
  b.set_steps(a.steps());
  a.step({{std::span<double>(p), std::span<const double>(g)}});
  b.step({{std::span<double>(q), std::span<const double>(g)}});
  CHECK(p == q);
}

namespace {
// n values of N(0, scale) from seed.
std::vector<float> normal_floats(std::size_t n, float scale, unsigned seed) {
  std::mt19937 g(seed);
  std::normal_distribution<float> nd(0.f, scale);
  std::vector<float> v(n);
  for (float& x : v) x = nd(g);
  return v;
}
}  // namespace

// Buffers large enough for the threads to share (and not a whole number of 16-lane vectors): the
// float update against the formula in double, and the same bits on one thread and on two.
TEST_CASE("Adam in float on large buffers: the formula, whatever the thread count", "[optim]") {
  const std::size_t n1 = 70001, n2 = 33;
  AdamConfig cfg{1e-3};
  cfg.weight_decay = 0.01;
  const int saved = omp_get_max_threads();
  std::vector<float> result[2];
  for (int threads : {1, 2}) {
    omp_set_num_threads(threads);
    std::vector<float> p1 = normal_floats(n1, 1.f, 1), p2 = normal_floats(n2, 1.f, 2);
    std::vector<double> ref(p1.begin(), p1.end()), m(n1), v(n1);
    Adam<float> opt(n1 + n2, cfg);
    double worst = 0;
    for (int t = 1; t <= 3; ++t) {
      const std::vector<float> g1 = normal_floats(n1, 1e-2f, 10 + t),
                               g2 = normal_floats(n2, 1e-2f, 20 + t);
      opt.step({{std::span<float>(p1), std::span<const float>(g1)},
                {std::span<float>(p2), std::span<const float>(g2)}});
      const double bc1 = 1 - std::pow(0.9, t), bc2 = 1 - std::pow(0.999, t);
      for (std::size_t i = 0; i < n1; ++i) {
        const double g = g1[i] + 0.01 * ref[i];
        m[i] = 0.9 * m[i] + 0.1 * g;
        v[i] = 0.999 * v[i] + 0.001 * g * g;
        const double step = 1e-3 / bc1 * m[i] / (std::sqrt(v[i]) / std::sqrt(bc2) + 1e-8);
        ref[i] -= step;
        // in float epsilons of the parameter: each step rounds p once (half an ulp)
        worst =
            std::max(worst, std::abs(p1[i] - ref[i]) / (std::max(1.0, std::abs(ref[i])) * 0x1p-23));
      }
    }
    CHECK(worst < 2.0);  // 3 steps
    result[threads - 1] = p1;
    result[threads - 1].insert(result[threads - 1].end(), p2.begin(), p2.end());
  }
  omp_set_num_threads(saved);
  CHECK(result[0] == result[1]);
}

TEST_CASE("clip_grad_norm in float on large buffers: the norm, whatever the thread count",
          "[optim]") {
  const int saved = omp_get_max_threads();
  double totals[2];
  std::vector<float> scaled[2];
  for (int threads : {1, 2}) {
    omp_set_num_threads(threads);
    std::vector<float> a = normal_floats(100003, 1e-3f, 5), b = normal_floats(17, 1e-3f, 6);
    long double ss = 0;
    for (float x : a) ss += static_cast<long double>(x) * x;
    for (float x : b) ss += static_cast<long double>(x) * x;
    const double expect = std::sqrt(static_cast<double>(ss));
    const std::vector<float> a0 = a;
    totals[threads - 1] = clip_grad_norm<float>({std::span<float>(a), std::span<float>(b)}, 0.1);
    CHECK(totals[threads - 1] == Approx(expect).epsilon(1e-12));
    const float coef = static_cast<float>(0.1 / (expect + 1e-6));
    REQUIRE(coef < 1.f);
    for (std::size_t i :
         {std::size_t{0}, std::size_t{16383}, std::size_t{16384}, std::size_t{100002}})
      CHECK(a[i] == a0[i] * coef);
    scaled[threads - 1] = a;
  }
  omp_set_num_threads(saved);
  CHECK(totals[0] == totals[1]);
  CHECK(scaled[0] == scaled[1]);
}
