// The critic probe on a real (tiny) run: its analytic dJ/da must agree with finite differences at
// a small step, whatever the action features, and it must refuse bad options and missing runs.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>

#include "rl/critic_probe.h"
#include "rl/trainer.h"
#include "test_dirs.h"
#include "tiny_run.h"

using namespace anymorph;

TEST_CASE("the critic probe's gradient matches finite differences at a small step") {
  for (const double k_max : {1000.0, 3.0}) {
    const auto dir = test::fresh_dir("critic_probe");
    rl::Td3Config cfg = test::tiny_config();
    cfg.critic = "anymorph";  // the token critic, whose action features the probe is about
    cfg.critic_act_k_max = k_max;
    rl::train(cfg, test::quiet_options(dir));
    rl::CriticProbeOptions opt;
    opt.states = 8;
    opt.steps = {1e-4, 0.2};
    const rl::CriticProbeResult r = rl::probe_critic(dir.string(), opt);
    INFO("k_max " << k_max << "\n" << rl::critic_probe_table(r));
    REQUIRE(r.rows.size() == 2);
    CHECK(r.critic == "anymorph");
    CHECK(r.act_k_max == k_max);
    CHECK(r.rows[0].morph == "cheetah_2_back");
    // At a step of 1e-4 even the 1000 rad features are resolved (1000 * 1e-4 = 0.1 rad).
    CHECK(r.rows[0].cosine > 0.99);
    CHECK(r.rows[0].sign_agree > 0.9);
    for (const auto& row : r.rows) {
      CHECK(std::isfinite(row.cosine));
      CHECK(row.grad_norm > 0);
      CHECK(row.fd_norm > 0);
    }
    CHECK_THAT(rl::critic_probe_json(r), Catch::Contains("\"h\": 0.2"));
    std::filesystem::remove_all(dir);
  }
}

TEST_CASE("the critic probe rejects bad options and runs without a checkpoint") {
  rl::CriticProbeOptions opt;
  opt.steps = {0};
  CHECK_THROWS_WITH(rl::probe_critic("/nonexistent", opt), Catch::Contains("positive"));
  opt.steps = {0.1};
  CHECK_THROWS_WITH(rl::probe_critic("/nonexistent/run", opt), Catch::Contains("does not exist"));
}
