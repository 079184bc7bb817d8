// Physics of the Bullet world: gravity, joint limits, motor direction, settling, stability of all
// 32 benchmark morphologies, state round trips.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>

#include "helpers.h"
#include "sim/world.h"

using namespace anymorph;
using namespace anymorph::sim;
using namespace anymorph::sim::test;
using Approx = Catch::Detail::Approx;

#if defined(__SANITIZE_ADDRESS__)
constexpr int kStabilitySteps = 100;  // sanitizers slow Bullet ~20x; the Release run does 1000
constexpr int kCompareSteps = 1000;   // physics steps of the two-pipeline comparisons
#else
constexpr int kStabilitySteps = 1000;
constexpr int kCompareSteps = 4000;
#endif

TEST_CASE("state round trip through Bullet's planar root") {
  for (const char* name : {"cheetah_7_full", "walker_7_main", "humanoid_2d_9_full", "hopper_3"}) {
    Env env(morph::make_benchmark(name));
    const int nq = env.model().nq;
    std::vector<double> q(nq), qd(nq);
    for (int i = 0; i < nq; ++i) {
      q[i] = env.model().qpos0[i] + 0.05 * std::sin(1.7 * i + 0.3);
      qd[i] = 0.8 * std::cos(0.9 * i + 0.1);
    }
    q[2] = 0.6;  // a large root angle exercises the anchor offset
    env.set_state(q, qd);
    INFO(name);
    for (int i = 0; i < nq; ++i) {
      CHECK(env.q()[i] == Approx(q[i]).margin(1e-12));
      CHECK(env.qdot()[i] == Approx(qd[i]).margin(1e-12));
    }
    // The root hinge turns about its anchor: the anchor's world position is x, z-offset only.
    const auto& kin = env.body_kinematics();
    const Eigen::Vector3d anchor = kin[0].pos + kin[0].quat * env.model().joint_anchor[0];
    const Eigen::Vector3d anchor0 = env.model().body_pos[0] + env.model().joint_anchor[0];
    CHECK(anchor.x() == Approx(anchor0.x() + q[0] - env.model().qpos0[0]).margin(1e-12));
    CHECK(anchor.z() == Approx(anchor0.z() + q[1] - env.model().qpos0[1]).margin(1e-12));
    // The torso's world angular velocity is the root hinge rate (axis +y).
    CHECK(kin[0].angvel.y() == Approx(env.model().root_axis_sign * qd[2]).margin(1e-12));
  }
}

TEST_CASE("free fall matches g") {
  // The cheetah never terminates, so it can fall from high up.
  Env env(morph::make_benchmark("cheetah_7_full"));
  set_pose(env, 20.0);
  const double z0 = env.q()[1];
  const std::vector<double> zero(env.act_size(), 0.0);
  const int n = 50;
  for (int i = 0; i < n; ++i) env.step(zero);
  const double t = n * env.model().rules.dt();
  const double g = 9.81, h = env.model().rules.timestep;
  // Semi-implicit Euler: the velocity is exact for constant gravity, the position lags by g h t/2.
  CHECK(env.qdot()[1] == Approx(-g * t).epsilon(1e-9));
  CHECK(env.q()[1] - z0 == Approx(-0.5 * g * t * t).margin(0.51 * g * h * t));
  CHECK(env.qdot()[0] == Approx(0).margin(1e-9));
  CHECK(env.qdot()[2] == Approx(0).margin(1e-9));
  for (int i = 3; i < env.model().nq; ++i) CHECK(env.qdot()[i] == Approx(0).margin(1e-9));
}

TEST_CASE("a joint driven into its limit under full torque stays within the limit") {
  // In the air (no contacts, no termination rules: the World itself), one motor at a time at
  // full torque against its upper limit.
  for (const char* name : {"cheetah_7_full", "walker_7_main", "hopper_5"}) {
    const Model md = compile_model(morph::make_benchmark(name));
    World world(md);
    for (int u = 0; u < md.nu; ++u) {
      const int d = md.motor_dof[u];
      std::vector<double> q = md.qpos0, qd(md.nq, 0), ctrl(md.nu, 0.0);
      q[1] += 10;  // 1.2 s of free fall drop 7.1 m: no floor contact
      world.set_state(q, qd);
      ctrl[u] = md.ctrl_hi[u];
      double worst = -1e9, last = 0;
      const int steps = static_cast<int>(1.2 / md.rules.timestep);
      for (int s = 0; s < steps; ++s) {
        REQUIRE(world.step(ctrl));
        world.get_state(q, qd);
        worst = std::max(worst, q[d] - md.range_hi[d]);
        last = q[d] - md.range_hi[d];
      }
      INFO(name << " " << md.dof_name[d] << " worst " << worst << " last " << last);
      // Never far past the limit on the way; pressed against it at the end wherever the motor
      // beats the spring there (not so in the cheetah, whose springs win at every upper limit).
      CHECK(worst < 0.02);
      if (md.gear[u] * md.ctrl_hi[u] > md.stiffness[d] * md.range_hi[d])
        CHECK(std::abs(last) < 0.02);
    }
  }
}

TEST_CASE("a motor's positive action turns its joint the way the axis says") {
  // Cheetah hinges turn about +y, walker hinges about -y.
  for (const char* name : {"cheetah_7_full", "walker_7_main"}) {
    Env env(morph::make_benchmark(name));
    const Model& md = env.model();
    for (int u = 0; u < md.nu; ++u) {
      set_pose(env, 2.0);  // in the air, no contacts
      std::vector<double> a(md.nu, 0.0);
      a[u] = 0.3;
      env.step(a);
      const int d = md.motor_dof[u], b = d - 2, p = md.parent[b];
      const auto& kin = env.body_kinematics();
      const Eigen::Vector3d axis_world = kin[b].quat * md.joint_axis[b];
      const double rel = (kin[b].angvel - kin[p].angvel).dot(axis_world);
      INFO(name << " " << md.motor_name[u]);
      CHECK(env.qdot()[d] > 0);
      CHECK(env.q()[d] > md.qpos0[d]);
      CHECK(rel == Approx(env.qdot()[d]).epsilon(1e-9));
      CHECK(std::abs(axis_world.y()) == Approx(1).epsilon(1e-9));
      // Sign in world terms: the child's relative spin about world y has the axis' sign.
      CHECK((kin[b].angvel.y() - kin[p].angvel.y()) * axis_world.y() > 0);
    }
  }
}

TEST_CASE("zero action from the initial pose settles without exploding") {
  // The cheetah comes to rest on its feet; the others fall (no balance without control) but
  // stay finite and slow down.
  for (const char* name : {"cheetah_7_full", "walker_7_main", "humanoid_2d_9_full", "hopper_5"}) {
    Env env(morph::make_benchmark(name));
    set_pose(env, 0.0);
    const std::vector<double> zero(env.act_size(), 0.0);
    const int n = static_cast<int>(10.0 / env.model().rules.dt());
    StepResult r;
    for (int i = 0; i < n; ++i) {
      env.step(zero, r);
      REQUIRE_FALSE(r.nonfinite);
      if (r.terminated) break;
    }
    double vmax = 0;
    for (double v : env.qdot()) vmax = std::max(vmax, std::abs(v));
    INFO(name << " max |qdot| " << vmax << " torso z " << env.body_kinematics()[0].pos.z());
    CHECK(all_finite(env.observation()));
    CHECK(vmax < 20);
    if (std::string(name) == "cheetah_7_full") {
      CHECK(vmax < 1e-3);
      CHECK_FALSE(r.terminated);
      // Resting on its feet: torso between the foot length and the model height.
      CHECK(env.body_kinematics()[0].pos.z() > 0.45);
      CHECK(env.body_kinematics()[0].pos.z() < 0.7);
      CHECK(std::abs(env.q()[2]) < 0.2);
    }
  }
}

TEST_CASE("1000 random-action steps on every benchmark morphology stay finite") {
  const auto names = morph::benchmark_names();
  REQUIRE(names.size() == 32);
  for (const std::string& name : names) {
    Env env(morph::make_benchmark(name));
    RandomPolicy policy(11);
    std::vector<double> a(env.act_size());
    env.reset(2);
    StepResult r;
    int episodes = 0;
    double worst = 0;
    for (int i = 0; i < kStabilitySteps; ++i) {
      policy(a);
      env.step(a, r);
      if (r.nonfinite || !all_finite(r.obs)) FAIL(name << ": " << r.reason);
      for (double v : env.qdot()) worst = std::max(worst, std::abs(v));
      if (r.terminated || r.truncated) {
        ++episodes;
        env.reset(100 + i);
      }
    }
    INFO(name << " episodes " << episodes << " max |qdot| " << worst);
    // Random torques never make a joint spin like an exploding simulation would.
    // Random full torques spin the light feet up to ~90 rad/s (MuJoCo sees the same); an
    // unstable integration would run away by orders of magnitude.
    CHECK(worst < 200);
  }
}

// One robot in our pipeline and in Bullet's own side by side, given the same states and
// controls: how far apart their states ever get, and on how many steps the robot touches.
struct SideBySide {
  explicit SideBySide(const Model& model)
      : md(model), ours(md), bullet(md, WorldOptions{.bullet_pipeline = true}) {}
  void set_state(const std::vector<double>& q, const std::vector<double>& qd) {
    ours.set_state(q, qd);
    bullet.set_state(q, qd);
  }
  void step(const std::vector<double>& ctrl) {
    REQUIRE(ours.step(ctrl));
    REQUIRE(bullet.step(ctrl));
    ours.get_state(q1, qd1);
    bullet.get_state(q2, qd2);
    for (int i = 0; i < md.nq; ++i)
      worst = std::max({worst, std::abs(q1[i] - q2[i]), std::abs(qd1[i] - qd2[i])});
    CHECK(ours.num_contacts() == bullet.num_contacts());
    contact_steps += ours.num_contacts() > 0;
  }
  const Model& md;
  World ours, bullet;
  std::vector<double> q1 = md.qpos0, qd1 = md.qpos0, q2 = md.qpos0, qd2 = md.qpos0;
  int contact_steps = 0;
  double worst = 0;
};

TEST_CASE("our shortcuts through Bullet's pipeline step as Bullet's own, bit for bit") {
  // Planar friction rows, floor contacts found directly and the one-island solve against
  // Bullet's two friction rows, broadphase and dispatch, and per-step islands: compound
  // colliders (several geoms on one body) and single shapes, feet landing, sliding, sticking and
  // leaving the floor, joints at their limits, and a reset in between (no stale point may
  // survive it).
  for (const char* name : {"cheetah_7_full", "cheetah_3_balanced", "walker_7_main",
                           "humanoid_2d_9_full", "hopper_5", "walker_2_main"}) {
    const Model md = compile_model(morph::make_benchmark(name));
    SideBySide run(md);
    REQUIRE(run.ours.planar_friction());
    REQUIRE_FALSE(run.bullet.planar_friction());
    std::vector<double> q, qd, ctrl(md.nu);
    RandomPolicy policy(5);
    const int steps = kCompareSteps;
    for (int s = 0; s < steps; ++s) {
      if (s == 0 || s == steps / 2) {
        q = md.qpos0;
        q[1] += s == 0 ? 0.05 : 0.2;  // dropped onto the floor, sliding as it lands
        qd.assign(md.nq, 0.0);
        qd[0] = s == 0 ? 0.5 : -1.0;
        run.set_state(q, qd);
      }
      policy(ctrl);
      for (int u = 0; u < md.nu; ++u) ctrl[u] = std::clamp(ctrl[u], md.ctrl_lo[u], md.ctrl_hi[u]);
      run.step(ctrl);
    }
    INFO(name << " steps with contact " << run.contact_steps << " largest difference "
              << run.worst);
    CHECK(run.contact_steps > steps / 20);
    CHECK(run.worst == 0);
  }
}

TEST_CASE("a hinge off the plane keeps Bullet's two friction rows") {
  // The other two shortcuts still apply and still step as Bullet's own pipeline does.
  morph::Morphology m = morph::make_benchmark("cheetah_7_full");
  m.bodies[1].joints[0].axis = {0.6, 0.8, 0};  // the back thigh swings out of the x-z plane
  const Model md = compile_model(m);
  SideBySide run(md);
  CHECK_FALSE(run.ours.planar_friction());
  run.set_state(md.qpos0, std::vector<double>(md.nq, 0.0));
  RandomPolicy policy(9);
  std::vector<double> ctrl(md.nu);
  for (int s = 0; s < kCompareSteps / 4; ++s) {
    policy(ctrl);
    run.step(ctrl);
  }
  INFO("steps with contact " << run.contact_steps << " largest difference " << run.worst);
  CHECK(run.contact_steps > 20);
  CHECK(run.worst == 0);
}
