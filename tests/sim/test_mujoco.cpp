// The MuJoCo backend: the same observation layout and tokens as Bullet's, the same steps as a
// direct MuJoCo rollout of the exported file, determinism, clear errors and `sim compare`.
#include <mujoco/mujoco.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>

#include "cli_run.h"
#include "helpers.h"
#include "morphologies/library.h"
#include "morphologies/mjcf.h"
#include "sim/env.h"
#include "test_dirs.h"

using namespace anymorph;
using anymorph::sim::test::RandomPolicy;

namespace {

const sim::EnvOptions kMujoco{sim::Physics::mujoco};

}  // namespace

TEST_CASE("every benchmark body has the same observation layout and tokens on both backends") {
  for (const std::string& name : morph::benchmark_names()) {
    INFO(name);
    const morph::Morphology m = morph::make_benchmark(name);
    sim::Env bullet(m), mujoco(m, kMujoco);
    CHECK(mujoco.physics() == sim::Physics::mujoco);
    REQUIRE(bullet.obs_size() == mujoco.obs_size());
    REQUIRE(bullet.act_size() == mujoco.act_size());
    CHECK(bullet.obs_tokens() == mujoco.obs_tokens());
    CHECK(bullet.act_tokens() == mujoco.act_tokens());
    // The same reset gives the same state, and the same state the same observation: body
    // positions, velocities and orientations come out of both engines in the same frames.
    const auto& ob = bullet.reset(7);
    const auto& om = mujoco.reset(7);
    for (int i = 0; i < bullet.model().nq; ++i) {
      CHECK(bullet.q()[i] == Approx(mujoco.q()[i]).margin(1e-12));
      CHECK(bullet.qdot()[i] == Approx(mujoco.qdot()[i]).margin(1e-12));
    }
    double worst = 0;
    for (int i = 0; i < bullet.obs_size(); ++i) worst = std::max(worst, std::abs(ob[i] - om[i]));
    CHECK(worst < 1e-6);
  }
}

TEST_CASE("the restricted layout reads the same state the same way on both backends") {
  const morph::Morphology m = morph::make_benchmark("walker_6_main");
  sim::Env bullet(m, {.observation = sim::Observation::restricted}),
      mujoco(m, {.physics = sim::Physics::mujoco, .observation = sim::Observation::restricted});
  const auto& ob = bullet.reset(11);
  const auto& om = mujoco.reset(11);
  double worst = 0, fastest = 0;
  for (int i = 0; i < bullet.obs_size(); ++i) {
    worst = std::max(worst, std::abs(ob[i] - om[i]));
    if (i % 19 == 17) fastest = std::max(fastest, std::abs(om[i]));
  }
  CHECK(worst < 1e-6);
  CHECK(fastest > 1e-4);  // the reset's velocity noise shows in the joint velocities
}

TEST_CASE(
    "a zero-action MuJoCo episode of a walker matches a direct rollout of the exported file") {
  const morph::Morphology m = morph::make_benchmark("walker_5_main");
  sim::Env env(m, kMujoco);
  env.reset(3);
  char err[1000] = "";
  const auto dir = anymorph::test::fresh_dir("mujoco_direct");
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "walker_5_main.xml").string();
  std::ofstream(path) << morph::write_mjcf(m);
  std::unique_ptr<mjModel, void (*)(mjModel*)> model(mj_loadXML(path.c_str(), nullptr, err, 1000),
                                                     mj_deleteModel);
  REQUIRE(model);
  std::unique_ptr<mjData, void (*)(mjData*)> data(mj_makeData(model.get()), mj_deleteData);
  // The exported file lists the root as slide x, slide z, hinge y and then the hinges in the
  // body order, which is also the environment's coordinate order.
  REQUIRE(model->nq == env.model().nq);
  for (int i = 0; i < model->nq; ++i) {
    data->qpos[i] = env.q()[i];
    data->qvel[i] = env.qdot()[i];
  }
  const std::vector<double> zero(env.act_size(), 0.0);
  sim::StepResult r;
  int steps = 0;
  while (!env.done()) {
    env.step(zero, r);
    for (int k = 0; k < env.model().rules.frame_skip; ++k) mj_step(model.get(), data.get());
    ++steps;
    for (int i = 0; i < model->nq; ++i) {
      REQUIRE(env.q()[i] == data->qpos[i]);
      REQUIRE(env.qdot()[i] == data->qvel[i]);
    }
  }
  CHECK(steps > 20);  // a real episode: the walker falls after a while, not at once
  std::filesystem::remove_all(dir);
}

TEST_CASE("MuJoCo episodes are deterministic for a seed, across resets and new environments") {
  const morph::Morphology m = morph::make_benchmark("humanoid_2d_9_full");
  auto rollout = [&](sim::Env& env, uint64_t seed) {
    RandomPolicy pi(seed);
    std::vector<double> a(env.act_size()), trace;
    sim::StepResult r;
    env.reset(seed);
    for (int t = 0; t < 300; ++t) {
      pi(a);
      env.step(a, r);
      trace.insert(trace.end(), r.obs.begin(), r.obs.end());
      trace.push_back(r.reward);
      if (r.terminated || r.truncated) env.reset(seed + t);
    }
    return trace;
  };
  sim::Env a(m, kMujoco), b(m, kMujoco);
  const auto first = rollout(a, 11);
  rollout(a, 99);  // another episode in between must not leak into the next one
  CHECK(rollout(a, 11) == first);
  CHECK(rollout(b, 11) == first);
}

TEST_CASE("a body MuJoCo refuses gets a clear error naming it, from the library and the CLI") {
  // A sphere of radius 1e-7 m has a mass far below what either engine can move.
  const std::string xml = R"(<mujoco model="speck">
  <worldbody>
    <geom name="floor" type="plane" size="40 40 40"/>
    <body name="torso" pos="0 0 1">
      <joint name="rootx" type="slide" axis="1 0 0"/>
      <joint name="rootz" type="slide" axis="0 0 1"/>
      <joint name="rooty" type="hinge" axis="0 1 0"/>
      <geom type="sphere" size="0.1"/>
      <body name="speck" pos="0 0 -0.2">
        <joint name="speck_joint" type="hinge" axis="0 1 0" range="-1 1"/>
        <geom type="sphere" size="1e-7"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="speck_joint" gear="1" ctrllimited="true" ctrlrange="-1 1"/></actuator>
</mujoco>)";
  const auto dir = anymorph::test::fresh_dir("mujoco_refuses");
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "speck.xml").string();
  std::ofstream(path) << xml;
  const morph::Morphology m = morph::resolve_morphology(path);
  for (const sim::Physics p : {sim::Physics::bullet, sim::Physics::mujoco}) {
    INFO(sim::physics_name(p));
    CHECK_THROWS_WITH(sim::Env(m, {p}), Catch::Contains("'speck'"));
    const auto r = anymorph::test::run("sim run --steps 5 --physics " +
                                       std::string(sim::physics_name(p)) + " --morph " + path);
    CHECK(r.code != 0);
    CHECK_THAT(r.out, Catch::StartsWith("anymorph: error:") && Catch::Contains("'speck'"));
  }
  std::filesystem::remove_all(dir);

  // What only MuJoCo checks: a contact dimension it has no model for (Bullet ignores condim).
  morph::Morphology odd = morph::make_benchmark("hopper_3");
  odd.bodies[1].geoms[0].condim = 2;
  CHECK_NOTHROW(sim::Env(odd));
  CHECK_THROWS_WITH(sim::Env(odd, kMujoco),
                    Catch::Contains("'hopper_3'") && Catch::Contains("MuJoCo refused it"));
  // An engine built from one robot's file for another robot's model is refused, not misread.
  const sim::Model walker = sim::compile_model(morph::make_benchmark("walker_7_main"));
  CHECK_THROWS_WITH(
      sim::make_engine(walker, morph::make_benchmark("walker_2_main"), sim::Physics::mujoco),
      Catch::Contains("walker_7_main") && Catch::Contains("bodies"));
}

TEST_CASE("sim compare prints both backends per body, as a table and as JSON") {
  const auto t = anymorph::test::run("sim compare --morph walker_2_main --episodes 3");
  REQUIRE(t.code == 0);
  CHECK_THAT(t.out, Catch::Contains("return mujoco") && Catch::Contains("walker_2_main") &&
                        Catch::Contains("drift over") && Catch::Contains("rows match"));
  const auto j =
      anymorph::test::run("sim compare --morph cheetah_2_back --policy zero --episodes 2 --json");
  REQUIRE(j.code == 0);
  CHECK_THAT(j.out, Catch::Contains("\"morph\":\"cheetah_2_back\"") &&
                        Catch::Contains("\"mujoco\":{\"mean_return\"") &&
                        Catch::Contains("\"bullet\":{\"mean_return\"") &&
                        Catch::Contains("\"time limit\":2") && Catch::Contains("\"drift\""));
  const auto bad = anymorph::test::run("sim compare --morph no_such_body");
  CHECK(bad.code != 0);
  CHECK_THAT(bad.out, Catch::Contains("no_such_body"));
}
