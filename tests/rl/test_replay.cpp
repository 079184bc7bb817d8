#include <catch2/catch.hpp>
#include <sstream>
#include <vector>

#include "rl/replay.h"
#include "rl/stats.h"

using anymorph::rl::Batch;
using anymorph::rl::ReplayBuffer;

TEST_CASE("replay buffer stores, wraps and samples transitions exactly") {
  ReplayBuffer buf(3, 2, 1);
  for (int i = 0; i < 5; ++i) {
    std::vector<double> o{double(i), double(10 * i)}, a{double(-i)}, o2{i + 0.5, 0.0};
    buf.add(o, a, 100.0 + i, o2, i == 4);
  }
  REQUIRE(buf.size() == 3);
  std::mt19937_64 rng(1);
  Batch b;
  buf.sample(64, rng, b);
  bool seen_terminal = false;
  for (int k = 0; k < b.size; ++k) {
    const int i = int(b.obs[2 * k]);
    REQUIRE(i >= 2);  // 0 and 1 were overwritten
    CHECK(b.obs[2 * k + 1] == float(10 * i));
    CHECK(b.act[k] == float(-i));
    CHECK(b.reward[k] == float(100 + i));
    CHECK(b.next_obs[2 * k] == float(i + 0.5));
    CHECK(b.not_done[k] == (i == 4 ? 0.f : 1.f));
    seen_terminal |= (i == 4);
  }
  CHECK(seen_terminal);
}

TEST_CASE("replay buffer rejects wrong sizes and non-finite values") {
  ReplayBuffer buf(4, 2, 1);
  std::vector<double> o{0, 0}, a{0}, bad_o{0}, nan_a{std::nan("")};
  CHECK_THROWS_WITH(buf.add(bad_o, a, 0, o, false),
                    Catch::Contains("obs has 1 values, expected 2"));
  CHECK_THROWS_WITH(buf.add(o, nan_a, 0, o, false), Catch::Contains("non-finite action[0]"));
  CHECK_THROWS_WITH(buf.add(o, a, INFINITY, o, false), Catch::Contains("non-finite reward"));
  CHECK(buf.size() == 0);
}

TEST_CASE("replay buffer round-trips through its binary form and checks dimensions") {
  ReplayBuffer buf(5, 3, 2);
  std::mt19937_64 g(7);
  for (int i = 0; i < 7; ++i) {
    std::vector<double> o{double(g() % 100), 1, 2}, a{0.5, -0.5}, o2{3, 4, double(i)};
    buf.add(o, a, i, o2, false);
  }
  std::stringstream ss;
  buf.write(ss);
  ReplayBuffer copy(5, 3, 2);
  copy.read(ss);
  std::mt19937_64 r1(3), r2(3);
  Batch b1, b2;
  buf.sample(20, r1, b1);
  copy.sample(20, r2, b2);
  CHECK(b1.obs == b2.obs);
  CHECK(b1.next_obs == b2.next_obs);
  CHECK(b1.reward == b2.reward);
  std::stringstream ss2;
  buf.write(ss2);
  ReplayBuffer other(5, 4, 2);
  CHECK_THROWS_WITH(other.read(ss2), Catch::Contains("obs 3"));
}

TEST_CASE("95% confidence interval uses Student's t") {
  std::vector<double> xs{1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  auto ci = anymorph::rl::mean_ci95(xs);
  CHECK(ci.mean == Approx(5.5));
  // sd = 3.02765, t(9) = 2.262 -> 2.262 * 3.02765 / sqrt(10) = 2.16574
  CHECK(ci.half_width == Approx(2.16574).epsilon(1e-4));
  std::vector<double> one{3};
  CHECK(anymorph::rl::mean_ci95(one).half_width == 0);
}
