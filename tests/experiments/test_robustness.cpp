// The corruption experiment's order and cumulative masks, on given attention vectors and on a
// model whose attention is known by construction; the attention matrix's shape and rows.
#include <catch2/catch.hpp>
#include <cmath>
#include <numeric>
#include <random>

#include "morphologies/library.h"
#include "rl/attention_map.h"
#include "rl/episode.h"
#include "rl/robustness.h"
#include "sim/env.h"

using namespace anymorph;

TEST_CASE("corruption order: most attended first, ties in index order") {
  const std::vector<double> imp{0.1, 0.4, 0.1, 0.3, 0.4, 0.0};
  CHECK(rl::corruption_order(imp) == std::vector<int>{1, 4, 3, 0, 2, 5});
  const std::vector<double> attn{0.2, 0.8, 0.0,   // motor 0
                                 0.6, 0.2, 0.2};  // motor 1
  const auto s = rl::sensor_importance(attn, 2, 3);
  REQUIRE(s.size() == 3);
  CHECK(s[0] == Approx(0.4));
  CHECK(s[1] == Approx(0.5));
  CHECK(s[2] == Approx(0.1));
  CHECK(rl::corruption_order(s) == std::vector<int>{1, 0, 2});
  CHECK_THROWS_WITH(rl::sensor_importance(attn, 3, 3), Catch::Contains("is not 3 x 3"));
}

TEST_CASE("corrupted count is ceil(c N_S), exact on decimal fractions") {
  CHECK(rl::corrupted_count(0.0, 10) == 0);
  CHECK(rl::corrupted_count(0.3, 10) == 3);  // 0.3 * 10 is 3.0000000000000004 in doubles
  CHECK(rl::corrupted_count(0.7, 10) == 7);
  CHECK(rl::corrupted_count(0.01, 10) == 1);
  CHECK(rl::corrupted_count(0.5, 57) == 29);
  CHECK(rl::corrupted_count(1.0, 57) == 57);
  CHECK_THROWS_WITH(rl::corrupted_count(1.5, 10), Catch::Contains("outside [0, 1]"));
  CHECK_THROWS(rl::corrupted_count(std::nan(""), 10));
}

TEST_CASE("corruption is cumulative: sensors corrupted at c0 stay corrupted at c1 > c0") {
  std::mt19937_64 g(7);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<double> imp(57);
  for (double& v : imp) v = u(g);
  const auto order = rl::corruption_order(imp);
  const auto fr = rl::default_fractions();
  for (std::size_t i = 0; i < fr.size(); ++i) {
    const auto mi = rl::corruption_mask(order, fr[i]);
    CHECK(std::accumulate(mi.begin(), mi.end(), 0) == rl::corrupted_count(fr[i], 57));
    // The corrupted set is a prefix of the order: every corrupted sensor outranks every clean one.
    double min_bad = 2, max_good = -1;
    for (int s = 0; s < 57; ++s) {
      if (mi[s])
        min_bad = std::min(min_bad, imp[s]);
      else
        max_good = std::max(max_good, imp[s]);
    }
    CHECK(min_bad >= max_good);
    for (std::size_t j = i + 1; j < fr.size(); ++j) {
      const auto mj = rl::corruption_mask(order, fr[j]);
      for (int s = 0; s < 57; ++s)
        if (mi[s]) CHECK(mj[s]);
    }
  }
}

TEST_CASE("fractions parse strictly and the AUC is the trapezoid rule") {
  CHECK(rl::parse_fractions("0,0.5,1", "--fractions") == std::vector<double>{0, 0.5, 1});
  CHECK_THROWS_WITH(rl::parse_fractions("0,0.5,0.2", "--fractions"),
                    Catch::Contains("must increase"));
  CHECK_THROWS_WITH(rl::parse_fractions("0,x", "--fractions"),
                    Catch::Contains("--fractions: 'x' is not a fraction"));
  CHECK_THROWS_WITH(rl::parse_fractions("0,1.2", "--fractions"), Catch::Contains("'1.2'"));
  const std::vector<double> x{0, 0.5, 1}, y{10, 6, 0};
  CHECK(rl::area_under_curve(x, y) == Approx(0.5 * 8 + 0.5 * 3));
  const std::vector<double> fr = rl::default_fractions();
  REQUIRE(fr.size() == 11);
  CHECK(fr[3] == Approx(0.3));
}

namespace {

// A model whose last cross-attention looks (almost) only at the sensor `target`: its token's
// embedding is e_0 + e_8, every other token's e_1 + e_9; the encoder passes its input through
// (zeroed residual branches), and the decoder's queries are a constant c (e_0 + e_8), keys the
// memory itself, so in both heads the score of `target` is about c * sqrt(8) above the rest.
policy::Model<float> attention_model(const std::vector<int>& obs_tokens, int target) {
  policy::ModelConfig mc;
  mc.D = 16, mc.M = 8, mc.d_model = 16, mc.heads = 2, mc.ff = 32, mc.layers = 1;
  policy::Model<float> m(mc, policy::Kind::Actor);
  m.init(3);
  auto E = m.param("obs_embedding.weight");  // [V_obs, D]
  std::fill(E.begin(), E.end(), 0.f);
  for (int t : obs_tokens) E[std::size_t(t) * 16 + 1] = E[std::size_t(t) * 16 + 9] = 1.f;
  const int tt = obs_tokens[target];
  E[std::size_t(tt) * 16 + 1] = E[std::size_t(tt) * 16 + 9] = 0.f;
  E[std::size_t(tt) * 16 + 0] = E[std::size_t(tt) * 16 + 8] = 1.f;
  auto P = m.param("obs_proj.weight");  // [d, D + M]: identity on the embedding, 0 on phi
  std::fill(P.begin(), P.end(), 0.f);
  for (int j = 0; j < 16; ++j) P[std::size_t(j) * 24 + j] = 1.f;
  auto zero = [&](const char* n) {
    auto t = m.param(n);
    std::fill(t.begin(), t.end(), 0.f);
  };
  zero("obs_proj.bias");
  zero("transformer.encoder.layers.0.self_attn.out_proj.weight");
  zero("transformer.encoder.layers.0.self_attn.out_proj.bias");
  zero("transformer.encoder.layers.0.linear2.weight");
  zero("transformer.encoder.layers.0.linear2.bias");
  auto W = m.param("transformer.decoder.layers.0.multihead_attn.in_proj_weight");  // [3d, d]
  auto b = m.param("transformer.decoder.layers.0.multihead_attn.in_proj_bias");    // [3d]
  for (int r = 0; r < 32; ++r)
    for (int c = 0; c < 16; ++c) W[std::size_t(r) * 16 + c] = (r >= 16 && r - 16 == c) ? 1.f : 0.f;
  for (int r = 0; r < 32; ++r) b[r] = 0.f;
  b[0] = b[8] = 4.f;
  return m;
}

}  // namespace

TEST_CASE("a model attending to one sensor: per-step rows are distributions, order puts it first") {
  const morph::Morphology body = morph::make_benchmark("cheetah_3_balanced");
  const sim::Env env(body);
  const int S = env.obs_size(), A = env.act_size();
  const int target = 19 * 2 + 16;  // the second leg's joint angle
  const policy::Model<float> actor = attention_model(env.obs_tokens(), target);

  rl::EpisodeOptions eo;
  eo.seed = 5;
  eo.max_steps = 15;
  eo.attention = true;
  int steps = 0;
  eo.on_attention = [&](int, std::span<const float> at) {
    REQUIRE(at.size() == std::size_t(A) * S);
    for (int a = 0; a < A; ++a) {
      double sum = 0;
      int arg = 0;
      for (int s = 0; s < S; ++s) {
        const float v = at[std::size_t(a) * S + s];
        CHECK(v >= 0.f);
        sum += v;
        if (v > at[std::size_t(a) * S + arg]) arg = s;
      }
      CHECK(sum == Approx(1.0).epsilon(1e-5));
      CHECK(arg == target);
      CHECK(at[std::size_t(a) * S + target] > 0.5f);
    }
    ++steps;
  };
  const rl::EpisodeTrace tr = rl::run_episode(actor, body, eo);
  CHECK(steps == tr.length);
  REQUIRE(tr.attn_mean.size() == std::size_t(A) * S);
  CHECK(rl::corruption_order(rl::sensor_importance(tr.attn_mean, A, S)).front() == target);

  rl::RobustnessOptions ro;
  ro.fractions = {0, 1.0 / S, 0.5, 1};
  ro.seeds = {5};
  ro.max_episode_steps = 15;
  const rl::RobustnessResult r = rl::robustness(actor, {body}, ro);
  REQUIRE(r.morphs.size() == 1);
  const auto& order = r.morphs[0].order.at(0);
  CHECK(order.front() == target);
  const auto mask = rl::corruption_mask(order, 1.0 / S);  // exactly the attended sensor
  CHECK(std::accumulate(mask.begin(), mask.end(), 0) == 1);
  CHECK(mask[target] == 1);
  // c = 0 is the clean episode itself.
  CHECK(r.morphs[0].returns[0][0] == tr.ret);
}

TEST_CASE("corruption changes what a policy sees, deterministically") {
  const morph::Morphology body = morph::make_benchmark("cheetah_2_back");
  policy::ModelConfig mc;
  mc.D = 8, mc.M = 8, mc.d_model = 16, mc.heads = 2, mc.ff = 32, mc.layers = 1;
  policy::Model<float> actor(mc, policy::Kind::Actor);
  actor.init(11);
  // A head large enough that the actions depend visibly on the inputs.
  for (float& w : actor.param("head.weight")) w *= 300.f;
  rl::RobustnessOptions ro;
  ro.fractions = {0, 0.5, 1};
  ro.seeds = {1, 2};
  ro.max_episode_steps = 30;
  const rl::RobustnessResult a = rl::robustness(actor, {body}, ro);
  const rl::RobustnessResult b = rl::robustness(actor, {body}, ro);
  REQUIRE(a.morphs[0].returns.size() == 2);
  for (int s = 0; s < 2; ++s) {
    CHECK(a.morphs[0].returns[s] == b.morphs[0].returns[s]);  // same seeds, same numbers
    CHECK(a.morphs[0].returns[s][2] != a.morphs[0].returns[s][0]);
  }
  CHECK(a.morphs[0].auc[0] == Approx(rl::area_under_curve(ro.fractions, a.morphs[0].returns[0])));
  const std::string csv = rl::robustness_csv(a);
  CHECK(csv.rfind("morph,seed,fraction,corrupted,return\n", 0) == 0);
  CHECK(csv.find("cheetah_2_back,2,1,38,") != std::string::npos);  // all 38 sensors at c = 1
}

TEST_CASE("attention map: motors x sensors, named, max over time of distributions") {
  const morph::Morphology body = morph::make_benchmark("cheetah_3_back");
  policy::ModelConfig mc;
  mc.D = 8, mc.M = 8, mc.d_model = 16, mc.heads = 2, mc.ff = 32, mc.layers = 1;
  policy::Model<float> actor(mc, policy::Kind::Actor);
  actor.init(2);
  const rl::AttentionMap a = rl::attention_map(actor, body, sim::Physics::bullet, 0, 25);
  CHECK(a.n_a == 2);
  CHECK(a.n_s == 57);
  REQUIRE(a.max.size() == 2u * 57);
  REQUIRE(a.motors.size() == 2);
  REQUIRE(a.sensors.size() == 57);
  CHECK(a.sensors[0] == "torso:x");
  CHECK(a.sensors[19 + 16] == a.sensors[19].substr(0, a.sensors[19].find(':')) + ":angle");
  for (int m = 0; m < a.n_a; ++m) {
    double sum_max = 0, sum_mean = 0;
    for (int s = 0; s < a.n_s; ++s) {
      const double mx = a.max[std::size_t(m) * a.n_s + s], mn = a.mean[std::size_t(m) * a.n_s + s];
      CHECK(mx <= 1.0);
      CHECK(mx >= mn - 1e-7);
      sum_max += mx, sum_mean += mn;
    }
    CHECK(sum_mean == Approx(1.0).epsilon(1e-5));  // a mean of distributions is one
    CHECK(sum_max >= 1.0 - 1e-6);                  // the max over time covers at least one
  }
  const std::string csv = rl::attention_csv(a);
  CHECK(csv.rfind("motor,torso:x,torso:y,", 0) == 0);
  CHECK(std::count(csv.begin(), csv.end(), '\n') == 3);
}
