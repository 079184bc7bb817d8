// Environment API: observation layout, tokens, rewards, terminations, time limit, errors,
// determinism and the vectorised runner.
#include <catch2/catch.hpp>
#include <cmath>
#include <numbers>

#include "helpers.h"
#include "morphologies/geometry.h"
#include "morphologies/library.h"
#include "sim/observation.h"
#include "sim/vec_env.h"

using namespace anymorph;
using namespace anymorph::sim;
using namespace anymorph::sim::test;
using Approx = Catch::Detail::Approx;

TEST_CASE("observation has 19 values per body and one action per motor") {
  for (const char* name : {"cheetah_7_full", "cheetah_2_back", "walker_4_main",
                           "humanoid_2d_7_left_arm", "hopper_3"}) {
    const morph::Morphology m = morph::make_benchmark(name);
    Env env(m);
    INFO(name);
    CHECK(env.obs_size() == 19 * static_cast<int>(m.bodies.size()));
    CHECK(env.act_size() == static_cast<int>(m.motors.size()));
    CHECK(env.obs_tokens().size() == static_cast<size_t>(env.obs_size()));
    CHECK(env.act_tokens().size() == static_cast<size_t>(env.act_size()));
    const std::vector<double>& o = env.reset(3);
    REQUIRE(o.size() == static_cast<size_t>(env.obs_size()));
    // Torso x is the reference: 0 for the torso, relative for the rest; torso 17-19 are 0.
    CHECK(o[0] == 0.0);
    CHECK(o[16] == 0.0);
    CHECK(o[17] == 0.0);
    CHECK(o[18] == 0.0);
    const auto& kin = env.body_kinematics();
    for (int b = 0; b < env.model().nbody; ++b) {
      CHECK(o[19 * b + 0] == Approx(kin[b].pos.x() - kin[0].pos.x()).margin(1e-12));
      CHECK(o[19 * b + 2] == Approx(kin[b].pos.z()).margin(1e-12));
      // Limb-type one-hot.
      int hot = 0;
      for (int i = 12; i < 16; ++i) hot += o[19 * b + i] == 1.0;
      CHECK(hot == (m.bodies[b].limb_type >= 0 ? 1 : 0));
      if (m.bodies[b].limb_type >= 0) CHECK(o[19 * b + 12 + m.bodies[b].limb_type] == 1.0);
    }
  }
}

TEST_CASE("observation: torso x relative, body positions follow the model pose") {
  Env env(morph::make_benchmark("cheetah_7_full"));
  std::vector<double> q = env.model().qpos0, qd(env.model().nq, 0);
  q[0] = 3.25;  // root x far from 0: positions stay relative
  env.set_state(q, qd);
  const auto& o = env.observation();
  const int bthigh = body_index(env.model(), "bthigh");
  // bthigh is at pos (-.5, 0, 0) from the torso in the model pose.
  CHECK(o[19 * bthigh + 0] == Approx(-0.5).margin(1e-9));
  CHECK(o[19 * bthigh + 2] == Approx(0.7).margin(1e-9));
  CHECK(env.body_kinematics()[0].pos.x() == Approx(3.25).margin(1e-9));
}

TEST_CASE("observation: linear velocity is clipped to [-10, 10], angular is not") {
  Env env(morph::make_benchmark("walker_7_main"));
  const int nq = env.model().nq;
  std::vector<double> qd(nq, 0);
  qd[0] = 25;  // root x
  qd[1] = -4;  // root z
  qd[2] = 15;  // root angle
  set_pose(env, 1.0, qd);
  const auto& o = env.observation();
  CHECK(o[3] == 10.0);
  CHECK(o[5] == Approx(-4).margin(1e-9));
  CHECK(o[7] == Approx(15).margin(1e-9));  // world y angular velocity of the torso
  for (int b = 0; b < env.model().nbody; ++b) {
    CHECK(std::abs(o[19 * b + 3]) <= 10.0);
    CHECK(std::abs(o[19 * b + 5]) <= 10.0);
  }
}

TEST_CASE("exp map of known rotations, angle in [0, pi]") {
  const Eigen::Vector3d axis = Eigen::Vector3d(1, 2, 3).normalized();
  const Eigen::Vector3d e = exp_map(Eigen::Quaterniond(Eigen::AngleAxisd(2.5, axis)));
  CHECK((e - 2.5 * axis).norm() < 1e-12);
  // 4 rad about axis is 2 pi - 4 about -axis; the sign of q must not matter.
  Eigen::Quaterniond q(Eigen::AngleAxisd(4.0, axis));
  const Eigen::Vector3d e2 = exp_map(q);
  CHECK((e2 + (2 * std::numbers::pi - 4.0) * axis).norm() < 1e-12);
  q.coeffs() = -q.coeffs();
  CHECK((exp_map(q) - e2).norm() < 1e-12);
  CHECK(exp_map(Eigen::Quaterniond::Identity()).norm() == 0.0);

  // In the environment: the torso turned 0.7 rad about +y reads (0, 0.7, 0); a walker thigh
  // (axis -y) bent by +0.3 rad turns -0.3 about world y: it reads (0, 0.4, 0).
  Env env(morph::make_benchmark("walker_7_main"));
  std::vector<double> q0 = env.model().qpos0, qd(env.model().nq, 0);
  q0[2] = 0.7;
  const int left1 = body_index(env.model(), "left1");
  q0[left1 + 2] = 0.3;
  q0[1] += 1;
  env.set_state(q0, qd);
  const auto& o = env.observation();
  CHECK(o[9] == Approx(0).margin(1e-9));
  CHECK(o[10] == Approx(0.7).margin(1e-9));
  CHECK(o[11] == Approx(0).margin(1e-9));
  CHECK(o[19 * left1 + 10] == Approx(0.7 - 0.3).margin(1e-9));
}

TEST_CASE("joint angle normalised to its range in degrees") {
  Env env(morph::make_benchmark("cheetah_7_full"));
  const Model& md = env.model();
  const int b = body_index(md, "bthigh");  // range -.52 1.05 rad
  std::vector<double> q = md.qpos0, qd(md.nq, 0);
  q[b + 2] = 0.3;
  q[1] += 1;
  env.set_state(q, qd);
  const auto& o = env.observation();
  const double r2d = 180 / std::numbers::pi;
  const double lo = -0.52 * r2d, hi = 1.05 * r2d;
  CHECK(o[19 * b + 16] == Approx((0.3 * r2d - lo) / (hi - lo)).epsilon(1e-9));
  CHECK(o[19 * b + 17] == Approx((180 + lo) / 360).epsilon(1e-12));
  CHECK(o[19 * b + 18] == Approx((180 + hi) / 360).epsilon(1e-12));
  // At the lower limit the normalised angle is 0, at the upper 1.
  q[b + 2] = -0.52;
  env.set_state(q, qd);
  CHECK(env.observation()[19 * b + 16] == Approx(0).margin(1e-9));
  // Walker ranges are in degrees in the file: -75..75 -> 0.5 at the model pose.
  Env w(morph::make_benchmark("walker_7_main"));
  const int l2 = body_index(w.model(), "left2");
  set_pose(w, 1.0);
  CHECK(w.observation()[19 * l2 + 16] == Approx(0.5).margin(1e-9));
  CHECK(w.observation()[19 * l2 + 17] == Approx(105.0 / 360).epsilon(1e-12));
}

TEST_CASE("the restricted layout gives each hinge's raw angle and velocity, the rest unchanged") {
  for (const char* name : {"cheetah_7_full", "walker_7_main", "humanoid_2d_9_full", "hopper_5"}) {
    INFO(name);
    const morph::Morphology m = morph::make_benchmark(name);
    Env bench(m), restricted(m, {.observation = Observation::restricted});
    CHECK(restricted.observation_layout() == Observation::restricted);
    bench.reset(5);
    restricted.reset(5);
    // A moving state, so that the velocities are not zero.
    const std::vector<double> act(bench.act_size(), 0.7);
    for (int t = 0; t < 5; ++t) {
      bench.step(act);
      restricted.step(act);
    }
    const Model& md = restricted.model();
    const auto& ob = bench.observation();
    const auto& o = restricted.observation();
    REQUIRE(o.size() == ob.size());
    for (int b = 0; b < md.nbody; ++b) {
      INFO(md.body_name[b]);
      for (int i = 0; i < 16; ++i) CHECK(o[19 * b + i] == ob[19 * b + i]);
      CHECK(o[19 * b + 16] == restricted.q()[hinge_dof(b)]);
      CHECK(o[19 * b + 17] == restricted.qdot()[hinge_dof(b)]);
      CHECK(o[19 * b + 18] == 0);
    }
    // The velocities are there: some hinge moves.
    double fastest = 0;
    for (int b = 0; b < md.nbody; ++b) fastest = std::max(fastest, std::abs(o[19 * b + 17]));
    CHECK(fastest > 0.1);
  }
  CHECK(parse_observation("restricted") == Observation::restricted);
  CHECK(std::string(observation_name(Observation::benchmark)) == "benchmark");
  CHECK_THROWS_WITH(parse_observation("full"), Catch::Contains("benchmark or restricted"));
}

TEST_CASE("same seed, same trajectory; reset restores without rebuilding") {
  const morph::Morphology m = morph::make_benchmark("cheetah_5_front");
  Env a(m), b(m);
  RandomPolicy pa(9), pb(9);
  std::vector<double> act(a.act_size());
  auto run = [&](Env& e, RandomPolicy& p, uint64_t seed) {
    std::vector<double> trace = e.reset(seed);
    StepResult r;
    for (int i = 0; i < 150; ++i) {
      p(act);
      e.step(act, r);
      trace.insert(trace.end(), r.obs.begin(), r.obs.end());
      trace.push_back(r.reward);
    }
    return trace;
  };
  const auto t1 = run(a, pa, 42);
  const auto t2 = run(b, pb, 42);
  CHECK(t1 == t2);
  // The same env, reset after an episode, reproduces the fresh env exactly.
  RandomPolicy pc(9);
  const auto t3 = run(a, pc, 42);
  CHECK(t1 == t3);
  RandomPolicy pd(9);
  const auto t4 = run(b, pd, 43);
  CHECK(t1 != t4);
}

TEST_CASE("reset noise follows the family rules") {
  Env c(morph::make_benchmark("cheetah_7_full"));
  Env w(morph::make_benchmark("walker_7_main"));
  double cmax = 0, wmax = 0, cvmax = 0;
  for (uint64_t s = 0; s < 20; ++s) {
    c.reset(s);
    w.reset(s);
    for (int i = 0; i < c.model().nq; ++i) {
      cmax = std::max(cmax, std::abs(c.q()[i] - c.model().qpos0[i]));
      cvmax = std::max(cvmax, std::abs(c.qdot()[i]));
    }
    for (int i = 0; i < w.model().nq; ++i) {
      wmax = std::max({wmax, std::abs(w.q()[i] - w.model().qpos0[i]), std::abs(w.qdot()[i])});
    }
  }
  CHECK(cmax <= 0.1 + 1e-12);
  CHECK(cmax > 0.05);
  CHECK(cvmax > 0.1);  // 0.1 N(0,1): some draws exceed one sigma
  CHECK(cvmax < 0.6);
  CHECK(wmax <= 0.005 + 1e-12);
  CHECK(wmax > 0.002);
  // Slide z starts at its ref (walker 1.25), not at the torso height.
  CHECK(w.q()[1] == Approx(1.25).margin(0.005));
}

TEST_CASE("rewards on scripted states") {
  // Cheetah in the air moving at 2 m/s with zero action: reward = forward speed.
  Env c(morph::make_benchmark("cheetah_7_full"));
  std::vector<double> qd(c.model().nq, 0);
  qd[0] = 2;
  set_pose(c, 3.0, qd);
  std::vector<double> zero(c.act_size(), 0.0), ones(c.act_size(), 1.0);
  StepResult r = c.step(zero);
  CHECK(r.reward == Approx(2).epsilon(1e-6));
  // With torque the legs swing and the torso's x moves relative to the COM; the reward is still
  // root x's displacement over dt = 0.04 s minus 0.1 |a|^2.
  set_pose(c, 3.0, qd);
  const double x0 = c.q()[0];
  r = c.step(ones);
  CHECK(r.reward == Approx((c.q()[0] - x0) / 0.04 - 0.1 * c.act_size()).epsilon(1e-12));
  CHECK(r.reward != Approx(2 - 0.1 * c.act_size()).epsilon(1e-3));
  // Walker standing still in the air: alive bonus minus 0.001 |a|^2.
  Env w(morph::make_benchmark("walker_7_main"));
  std::vector<double> wa(w.act_size(), 0.5);
  set_pose(w, 0.0);
  r = w.step(wa);
  CHECK_FALSE(r.terminated);
  CHECK(r.reward == Approx(1 - 0.001 * 0.25 * w.act_size()).margin(0.05));  // small x drift
}

TEST_CASE("terminations on scripted states") {
  Env w(morph::make_benchmark("walker_7_main"));
  const int nq = w.model().nq;
  std::vector<double> zero(w.act_size(), 0.0), qd(nq, 0);
  std::vector<double> q = w.model().qpos0;
  q[2] = 1.2;  // pushed over
  w.set_state(q, qd);
  StepResult r = w.step(zero);
  CHECK(r.terminated);
  CHECK_FALSE(r.truncated);
  CHECK(r.reason.find("angle") != std::string::npos);
  CHECK_THROWS_AS(w.step(zero), std::logic_error);
  // Root z below walker_7_main's 0.8 (a pose with the feet under the floor, so checked on the
  // rule itself), and a walker tipping over under gravity ends its episode on its own.
  q = w.model().qpos0;
  q[1] = 0.7;
  CHECK(termination_reason(w.model().rules, q, qd).find("root z") != std::string::npos);
  q[1] = 2.05;
  CHECK(termination_reason(w.model().rules, q, qd).find("root z") != std::string::npos);
  q[1] = 1.25;
  CHECK(termination_reason(w.model().rules, q, qd).empty());
  q = w.model().qpos0;
  q[2] = 0.5;
  w.set_state(q, qd);
  int t = 0;
  for (; t < 500 && !r.terminated; ++t) r = w.step(zero);
  CHECK(r.terminated);
  CHECK(t < 500);
  // walker_4_main has its own table limits (0.664, 1.864).
  CHECK(morph::make_benchmark("walker_4_main").name == "walker_4_main");
  Env w4(morph::make_benchmark("walker_4_main"));
  CHECK(w4.model().rules.z_lo == 0.664);
  CHECK(w4.model().rules.z_hi == 1.864);
  CHECK(Env(morph::make_benchmark("hopper_4")).model().rules.z_lo == 0.6);
  // Humanoid above 2.1 terminates.
  Env h(morph::make_benchmark("humanoid_2d_9_full"));
  std::vector<double> hq = h.model().qpos0, hqd(h.model().nq, 0);
  hq[1] = 2.3;
  h.set_state(hq, hqd);
  CHECK(h.step(std::vector<double>(h.act_size(), 0.0)).terminated);
  // A cheetah upside down never terminates.
  Env c(morph::make_benchmark("cheetah_7_full"));
  std::vector<double> cq = c.model().qpos0, cqd(c.model().nq, 0);
  cq[2] = 3.0;
  cq[1] += 0.5;
  c.set_state(cq, cqd);
  std::vector<double> ca(c.act_size(), 0.0);
  for (int i = 0; i < 100; ++i) REQUIRE_FALSE(c.step(ca).terminated);
  // Hopper: a state entry beyond 100 terminates.
  Env hop(morph::make_benchmark("hopper_5"));
  std::vector<double> pq = hop.model().qpos0, pqd(hop.model().nq, 0);
  pqd[4] = 150;
  pq[1] += 1;
  hop.set_state(pq, pqd);
  r = hop.step(std::vector<double>(hop.act_size(), 0.0));
  CHECK(r.terminated);
  CHECK(r.reason.find("bounded") != std::string::npos);
}

TEST_CASE("the derivation rule for new variants scales the lower limit with the stand height") {
  const ZLimits z = derive_z_limits({0.8, 2.0}, 1.2, 0.9);
  CHECK(z.lo == Approx(0.6));
  CHECK(z.hi == Approx(1.8));
  CHECK_THROWS_WITH(derive_z_limits({0.8, 2.0}, 1.2, -0.1), Catch::Contains("stand heights"));
  // Against the benchmark's own constants, applied to the table's variants (sim/README.md: within
  // 0.13).
  for (const char* name : {"walker_2_main", "walker_3_main", "walker_4_main", "walker_5_main"}) {
    const morph::Morphology v = morph::make_benchmark(name);
    const morph::Morphology& t = morph::family_template("walker");
    const auto stand = [](const morph::Morphology& m) {
      return m.bodies[0].joints[1].ref - morph::lowest_point(m);
    };
    const ZLimits d = derive_z_limits({0.8, 2.0}, stand(t), stand(v));
    const Rules r = rules_for(v);
    INFO(name << " derived " << d.lo << " table " << r.z_lo);
    CHECK(std::abs(d.lo - r.z_lo) < 0.13);
    CHECK(d.hi - d.lo == Approx(r.z_hi - r.z_lo));
  }
  // A random walker variant gets derived limits; the template's own are the table's.
  const auto variants = morph::random_variants("walker", 3, 5);
  for (const auto& v : variants) {
    Env e(v);
    CHECK(e.model().rules.limits_source.find("derived") != std::string::npos);
    CHECK(e.model().rules.z_hi - e.model().rules.z_lo == Approx(1.2));
    // It must not terminate at its own reset pose.
    e.reset(1);
    CHECK(termination_reason(e.model().rules, e.q(), e.qdot()).empty());
  }
}

TEST_CASE("a length variant ends by its base body's limits, scaled to its stand height") {
  const auto stand = [](const morph::Morphology& m) {
    return m.bodies[0].joints[1].ref - morph::lowest_point(m);
  };
  // walker_4_main is the one the template's rule misses (0.79 against its 0.664); hopper_3 too.
  for (const char* name : {"walker_4_main", "hopper_3", "walker_7_main"}) {
    const morph::Morphology body = morph::make_benchmark(name);
    const Rules own = rules_for(body);
    for (const morph::Morphology& v : morph::length_variants(body, 3, 2, 0.05)) {
      REQUIRE(v.base == name);
      const Rules r = rules_for(v);
      INFO(v.name << ": " << r.z_lo << " (" << r.limits_source << ")");
      CHECK(r.limits_source ==
            std::string("derived from ") + name + " (its base) by stand height ratio");
      CHECK(r.z_lo == Approx(own.z_lo * stand(v) / stand(body)));
      if (std::isfinite(own.z_hi))
        CHECK(r.z_hi - r.z_lo == Approx(own.z_hi - own.z_lo));
      else
        CHECK(r.z_hi == own.z_hi);
      // The variant must not end at its own reset pose.
      Env e(v);
      e.reset(1);
      CHECK(termination_reason(e.model().rules, e.q(), e.qdot()).empty());
    }
  }
  // Without a base (a variant written before bases were recorded), the template's rule.
  morph::Morphology v =
      morph::length_variants(morph::make_benchmark("walker_4_main"), 1, 2, 0.05)[0];
  v.base.clear();
  CHECK(rules_for(v).limits_source == "derived from walker_7_main by stand height ratio");
  CHECK(rules_for(v).z_lo > 0.75);
  // A base that is not in the family's table is the template's rule too.
  v.base = "hopper_3";
  CHECK(rules_for(v).limits_source == "derived from walker_7_main by stand height ratio");
}

TEST_CASE("truncation at 1000 steps is not termination") {
  Env c(morph::make_benchmark("cheetah_2_front"));
  c.reset(0);
  std::vector<double> a(c.act_size(), 0.0);
  StepResult r;
  for (int i = 1; i < 1000; ++i) {
    c.step(a, r);
    REQUIRE_FALSE(r.truncated);
    REQUIRE_FALSE(r.terminated);
  }
  c.step(a, r);
  CHECK(r.truncated);
  CHECK_FALSE(r.terminated);
  CHECK(r.reason == "time limit");
  CHECK(c.elapsed_steps() == 1000);
}

TEST_CASE("bad actions get clear errors") {
  Env c(morph::make_benchmark("cheetah_7_full"));
  c.reset(0);
  std::vector<double> short_a(3, 0.0);
  CHECK_THROWS_WITH(c.step(short_a), Catch::Contains("has 3 values, expected 6"));
  std::vector<double> nan_a(6, 0.0);
  nan_a[4] = std::nan("");
  CHECK_THROWS_WITH(c.step(nan_a), Catch::Contains("value 4") && Catch::Contains("not finite"));
  nan_a[4] = INFINITY;
  CHECK_THROWS_AS(c.step(nan_a), std::invalid_argument);
  // The env is still usable after a rejected action.
  CHECK_NOTHROW(c.step(std::vector<double>(6, 0.0)));
}

TEST_CASE("a non-finite physics state ends the episode and never reaches the observation") {
  Env c(morph::make_benchmark("cheetah_7_full"));
  std::vector<double> qd(c.model().nq, 0);
  qd[3] = 1e300;  // overflows in the first step
  qd[4] = -1e300;
  set_pose(c, 1.0, qd);
  const std::vector<double> before = c.observation();
  StepResult r = c.step(std::vector<double>(c.act_size(), 0.0));
  CHECK(r.nonfinite);
  CHECK(r.terminated);
  CHECK(r.reason.find("non-finite") != std::string::npos);
  CHECK(all_finite(r.obs));
  CHECK(std::isfinite(r.reward));
  // reset() restores a working world.
  c.reset(1);
  r = c.step(std::vector<double>(c.act_size(), 0.0));
  CHECK_FALSE(r.nonfinite);
  CHECK(all_finite(r.obs));
}

TEST_CASE("VecEnv is deterministic for a seed whatever the thread count") {
  std::vector<morph::Morphology> ms;
  for (const char* n : {"cheetah_3_back", "walker_5_main", "hopper_4", "humanoid_2d_8_left_knee"})
    ms.push_back(morph::make_benchmark(n));
  auto run = [&](int threads) {
    VecEnv v(ms, threads, 77);
    RandomPolicy p(5);
    std::vector<std::vector<double>> acts(v.size());
    std::vector<StepResult> res;
    std::vector<double> trace;
    for (int t = 0; t < 120; ++t) {
      for (int i = 0; i < v.size(); ++i) {
        acts[i].resize(v.env(i).act_size());
        p(acts[i]);
      }
      v.step(acts, res);
      for (int i = 0; i < v.size(); ++i) {
        trace.push_back(res[i].reward);
        trace.insert(trace.end(), v.obs(i).begin(), v.obs(i).end());
      }
    }
    uint64_t eps = 0;
    for (int i = 0; i < v.size(); ++i) eps += v.episodes(i);
    trace.push_back(static_cast<double>(eps));
    return trace;
  };
  const auto one = run(1);
  CHECK(one == run(2));
  CHECK(one == run(1));
  // Hoppers fall within 120 steps: automatic resets happened.
  CHECK(one.back() > 4);
  VecEnv v(ms, 1, 1);
  std::vector<std::vector<double>> bad(3);
  std::vector<StepResult> res;
  CHECK_THROWS_WITH(v.step(bad, res), Catch::Contains("3 actions for 4"));
}

TEST_CASE("a custom MJCF robot gets the custom rules") {
  const std::string xml = R"(<mujoco model="two_link">
  <compiler angle="radian" inertiafromgeom="true"/>
  <option timestep="0.005"/>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 1" conaffinity="1"/>
    <body name="base" pos="0 0 0.5">
      <joint name="rx" type="slide" axis="1 0 0" limited="false"/>
      <joint name="rz" type="slide" axis="0 0 1" limited="false"/>
      <joint name="ry" type="hinge" axis="0 1 0" limited="false"/>
      <geom name="b" type="capsule" fromto="-0.3 0 0 0.3 0 0" size="0.05" conaffinity="0"/>
      <body name="leg" pos="0.3 0 0">
        <joint name="knee" type="hinge" axis="0 1 0" range="-1 1" limited="true" damping="1"/>
        <geom name="l" type="capsule" fromto="0 0 0 0 0 -0.4" size="0.04" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="knee" gear="20" ctrlrange="-1 1" ctrllimited="true"/></actuator>
</mujoco>)";
  Env env(morph::parse_mjcf(xml, "two_link.xml", "."));
  CHECK(env.model().family == "custom");
  CHECK(env.model().rules.timestep == 0.005);
  CHECK(env.model().rules.limits_source.find("custom") != std::string::npos);
  CHECK(env.obs_size() == 38);
  CHECK(env.act_size() == 1);
  // Lying low is fine (no height limits); flipped over is fallen.
  std::vector<double> q = env.model().qpos0, qd(env.model().nq, 0);
  CHECK(termination_reason(env.model().rules, q, qd).empty());
  q[2] = 1.5;
  CHECK(termination_reason(env.model().rules, q, qd).find("angle") != std::string::npos);
  env.reset(0);
  std::vector<double> a{1.0};
  for (int i = 0; i < 200; ++i) REQUIRE(all_finite(env.step(a).obs));
}
