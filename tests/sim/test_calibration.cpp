// Bullet calibrated against MuJoCo 2.2.2 (docs/physics.md): cheap pins of what the calibration
// changed, each a quantity that was off before it (numbers in the comments, sim compare's).
#include <catch2/catch.hpp>
#include <cmath>
#include <string>
#include <vector>

#include "helpers.h"
#include "morphologies/library.h"
#include "sim/env.h"

using namespace anymorph;
using anymorph::sim::test::RandomPolicy;

namespace {

// Mean episode length over seeds 1..n on one backend, zero or random actions.
double mean_length(const std::string& name, sim::Physics physics, bool random, int n) {
  sim::Env env(morph::make_benchmark(name), {physics});
  std::vector<double> a(env.act_size(), 0.0);
  sim::StepResult r;
  double total = 0;
  for (int seed = 1; seed <= n; ++seed) {
    env.reset(seed);
    RandomPolicy policy(seed);
    do {
      if (random) policy(a);
      env.step(a, r);
    } while (!r.terminated && !r.truncated);
    total += env.elapsed_steps();
  }
  return total / n;
}

}  // namespace

TEST_CASE("calibrated Bullet: the humanoid's zero-action fall lasts as long as MuJoCo's") {
  // Its knees start 2 degrees past their range; a hard pull-back kicked the torso and it fell at
  // 74 steps against MuJoCo's 92. MuJoCo's soft limit row eases them back.
  for (const char* name : {"humanoid_2d_9_full", "humanoid_2d_7_left_leg"}) {
    const double bullet = mean_length(name, sim::Physics::bullet, false, 4);
    const double mujoco = mean_length(name, sim::Physics::mujoco, false, 4);
    INFO(name << " bullet " << bullet << " mujoco " << mujoco);
    CHECK(std::abs(bullet - mujoco) <= 0.15 * mujoco);
  }
}

TEST_CASE("calibrated Bullet: the zero-action hopper balances as long as MuJoCo's") {
  // On rigid contacts it toppled at 123 steps against MuJoCo's 171 (hopper_5).
  const double bullet = mean_length("hopper_5", sim::Physics::bullet, false, 6);
  const double mujoco = mean_length("hopper_5", sim::Physics::mujoco, false, 6);
  INFO("bullet " << bullet << " mujoco " << mujoco);
  CHECK(std::abs(bullet - mujoco) <= 0.15 * mujoco);
}

TEST_CASE("calibrated Bullet: the cheetah rests as deep in its soft contacts as in MuJoCo") {
  // Hard contacts held the torso 5 cm higher than MuJoCo's soft ones (0.5885 vs 0.5385 m).
  sim::Env bullet(morph::make_benchmark("cheetah_7_full"));
  sim::Env mujoco(morph::make_benchmark("cheetah_7_full"), {sim::Physics::mujoco});
  bullet.reset(1);
  mujoco.reset(1);
  const std::vector<double> zero(bullet.act_size(), 0.0);
  for (int i = 0; i < 300; ++i) {
    bullet.step(zero);
    mujoco.step(zero);
  }
  const double zb = bullet.body_kinematics()[0].pos.z(), zm = mujoco.body_kinematics()[0].pos.z();
  INFO("torso z bullet " << zb << " mujoco " << zm);
  CHECK(std::abs(zb - zm) < 0.01);
  CHECK(std::abs(bullet.q()[2] - mujoco.q()[2]) < 0.02);
}
