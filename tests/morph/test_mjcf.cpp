// Parser and inertia: the templates' masses against MuJoCo's, the capsule tensor against a direct
// integration, coordinate/angle conventions, defaults, and the write/read round trip.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>

#include "morphologies/geometry.h"
#include "morphologies/library.h"
#include "morphologies/mjcf.h"
#include "morphologies/tokens.h"

using namespace anymorph::morph;

namespace {

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  REQUIRE(in.good());
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// template -> ordered (body, mass) from MuJoCo 2.2.2 (reference/template_masses.json in the
// fixtures folder, ANYMORPH_SHARED_DIR).
std::map<std::string, std::vector<std::pair<std::string, double>>> reference_masses() {
  const std::string json =
      slurp(std::string(ANYMORPH_SHARED_DIR) + "/reference/template_masses.json");
  std::map<std::string, std::vector<std::pair<std::string, double>>> out;
  for (const std::string& t : template_names()) {
    const size_t at = json.find("\"" + t + "\"");
    REQUIRE(at != std::string::npos);
    const size_t end = json.find("total_mass", at);
    const std::string block = json.substr(at, end - at);
    for (size_t p = block.find("\"name\""); p != std::string::npos;
         p = block.find("\"name\"", p + 1)) {
      const size_t q1 = block.find('"', block.find(':', p) + 1);
      const size_t q2 = block.find('"', q1 + 1);
      const size_t mass = block.find("\"mass\"", q2);
      REQUIRE(mass != std::string::npos);
      out[t].push_back(
          {block.substr(q1 + 1, q2 - q1 - 1), std::stod(block.substr(block.find(':', mass) + 1))});
    }
  }
  return out;
}

void require_same(const Morphology& a, const Morphology& b, double tol) {
  REQUIRE(a.name == b.name);
  REQUIRE(a.family == b.family);
  CHECK(a.option.timestep == Approx(b.option.timestep));
  CHECK(a.option.integrator == b.option.integrator);
  for (int k = 0; k < 3; ++k) {
    CHECK(a.option.gravity[k] == Approx(b.option.gravity[k]).margin(tol));
    CHECK(a.floor.friction[k] == Approx(b.floor.friction[k]).margin(tol));
  }
  CHECK(a.floor.contype == b.floor.contype);
  CHECK(a.floor.conaffinity == b.floor.conaffinity);
  REQUIRE(a.bodies.size() == b.bodies.size());
  for (size_t i = 0; i < a.bodies.size(); ++i) {
    const Body& x = a.bodies[i];
    const Body& y = b.bodies[i];
    INFO("body " << x.name);
    CHECK(x.name == y.name);
    CHECK(x.parent == y.parent);
    CHECK(x.motor == y.motor);
    CHECK(x.template_index == y.template_index);
    CHECK(x.limb_type == y.limb_type);
    CHECK(x.mass == Approx(y.mass).margin(tol));
    for (int k = 0; k < 3; ++k) {
      CHECK(x.pos[k] == Approx(y.pos[k]).margin(tol));
      CHECK(x.com[k] == Approx(y.com[k]).margin(tol));
    }
    for (int k = 0; k < 4; ++k) CHECK(x.quat[k] == Approx(y.quat[k]).margin(tol));
    for (int k = 0; k < 9; ++k) CHECK(x.inertia[k] == Approx(y.inertia[k]).margin(tol));
    REQUIRE(x.joints.size() == y.joints.size());
    for (size_t j = 0; j < x.joints.size(); ++j) {
      const Joint& p = x.joints[j];
      const Joint& q = y.joints[j];
      CHECK(p.name == q.name);
      CHECK(p.type == q.type);
      CHECK(p.limited == q.limited);
      for (int k = 0; k < 3; ++k) {
        CHECK(p.pos[k] == Approx(q.pos[k]).margin(tol));
        CHECK(p.axis[k] == Approx(q.axis[k]).margin(tol));
      }
      CHECK(p.range_lo == Approx(q.range_lo).margin(tol));
      CHECK(p.range_hi == Approx(q.range_hi).margin(tol));
      CHECK(p.stiffness == Approx(q.stiffness).margin(tol));
      CHECK(p.damping == Approx(q.damping).margin(tol));
      CHECK(p.armature == Approx(q.armature).margin(tol));
      CHECK(p.ref == Approx(q.ref).margin(tol));
    }
    REQUIRE(x.geoms.size() == y.geoms.size());
    for (size_t g = 0; g < x.geoms.size(); ++g) {
      const Geom& p = x.geoms[g];
      const Geom& q = y.geoms[g];
      CHECK(p.name == q.name);
      CHECK(p.type == q.type);
      CHECK(p.radius == Approx(q.radius).margin(tol));
      CHECK(p.half_length == Approx(q.half_length).margin(tol));
      CHECK(p.density == Approx(q.density).margin(tol));
      CHECK(p.mass == Approx(q.mass).margin(tol));
      CHECK(p.contype == q.contype);
      CHECK(p.conaffinity == q.conaffinity);
      for (int k = 0; k < 3; ++k) {
        CHECK(p.pos[k] == Approx(q.pos[k]).margin(tol));
        CHECK(p.friction[k] == Approx(q.friction[k]).margin(tol));
      }
      // q and -q are the same rotation
      const double s = p.quat[0] * q.quat[0] + p.quat[1] * q.quat[1] + p.quat[2] * q.quat[2] +
                       p.quat[3] * q.quat[3];
      CHECK(std::abs(s) == Approx(1).margin(tol));
    }
  }
  REQUIRE(a.motors.size() == b.motors.size());
  for (size_t k = 0; k < a.motors.size(); ++k) {
    CHECK(a.motors[k].name == b.motors[k].name);
    CHECK(a.motors[k].joint == b.motors[k].joint);
    CHECK(a.motors[k].gear == Approx(b.motors[k].gear).margin(tol));
    CHECK(a.motors[k].ctrllimited == b.motors[k].ctrllimited);
    CHECK(a.motors[k].ctrl_lo == Approx(b.motors[k].ctrl_lo).margin(tol));
    CHECK(a.motors[k].ctrl_hi == Approx(b.motors[k].ctrl_hi).margin(tol));
    CHECK(a.motors[k].template_index == b.motors[k].template_index);
  }
}

const char* kMinimal = R"(<mujoco model="mini">
  <compiler angle="radian"/>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 1"/>
    <body name="torso" pos="0 0 1">
      <joint name="rx" type="slide" axis="1 0 0"/>
      <joint name="rz" type="slide" axis="0 0 1"/>
      <joint name="ry" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="-0.5 0 0 0.5 0 0" size="0.05"/>
      <body name="arm" pos="0.5 0 0">
        <joint name="hip" type="hinge" axis="0 1 0" range="-1 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.5" size="0.04"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="hip" gear="50"/></actuator>
</mujoco>)";

}  // namespace

TEST_CASE("template masses match MuJoCo 2.2.2 to 0.1%", "[mjcf][mass]") {
  const auto ref = reference_masses();
  double worst = 0;
  std::string worst_body;
  for (const std::string& t : template_names()) {
    const Morphology m =
        load_mjcf(std::string(ANYMORPH_SOURCE_DIR) + "/morphologies/templates/" + t + ".xml");
    const auto& bodies = ref.at(t);
    REQUIRE(bodies.size() == m.bodies.size());
    for (size_t i = 0; i < bodies.size(); ++i) {
      INFO(t << " " << bodies[i].first);
      REQUIRE(m.bodies[i].name == bodies[i].first);
      const double rel = std::abs(m.bodies[i].mass - bodies[i].second) / bodies[i].second;
      CHECK(rel < 1e-3);
      if (rel > worst) {
        worst = rel;
        worst_body = t + "/" + bodies[i].first;
      }
    }
  }
  std::cout << "template masses: max relative error " << worst << " (" << worst_body << ")\n";
}

TEST_CASE("capsule inertia equals a direct volume integration", "[mjcf][inertia]") {
  // A tilted capsule off the body origin, integrated on a grid in the body frame.
  Body b;
  Geom g;
  g.radius = 0.1;
  g.half_length = 0.2;
  g.pos = {0.05, 0, -0.1};
  g.quat = quat_from_axis_angle({0, 1, 0}, 0.7);
  b.geoms = {g};
  compute_inertia_from_geoms(b);
  const double r = g.radius, h = g.half_length;
  const Vec3 axis = quat_rotate(g.quat, {0, 0, 1});
  const int n = 120;
  const double ext = h + r;
  const double dx = 2 * ext / n;
  double mass = 0;
  Vec3 com{0, 0, 0};
  std::array<double, 9> second{};  // sum m x_i x_j
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      for (int k = 0; k < n; ++k) {
        const Vec3 p{-ext + (i + 0.5) * dx, -ext + (j + 0.5) * dx, -ext + (k + 0.5) * dx};
        const double t = std::clamp(dot(p, axis), -h, h);
        if (norm(sub(p, scale(axis, t))) > r) continue;
        const double dm = g.density * dx * dx * dx;
        const Vec3 w = add(p, g.pos);
        mass += dm;
        com = add(com, scale(w, dm));
        for (int a = 0; a < 3; ++a)
          for (int c = 0; c < 3; ++c) second[a * 3 + c] += dm * w[a] * w[c];
      }
  com = scale(com, 1 / mass);
  CHECK(b.mass == Approx(mass).epsilon(5e-3));
  for (int a = 0; a < 3; ++a) CHECK(b.com[a] == Approx(com[a]).margin(1e-4));
  // I = sum m (|x|^2 delta - x x^T) about the COM
  const double trace = second[0] + second[4] + second[8] - mass * dot(com, com);
  for (int a = 0; a < 3; ++a)
    for (int c = 0; c < 3; ++c) {
      const double s = second[a * 3 + c] - mass * com[a] * com[c];
      const double I = (a == c ? trace : 0) - s;
      INFO("I[" << a << "][" << c << "]");
      CHECK(b.inertia[a * 3 + c] == Approx(I).margin(2e-3 * b.inertia[0]));
    }
}

TEST_CASE("global coordinates become local frames", "[mjcf]") {
  const Morphology hop = family_template("hopper");
  // torso at 1.75; thigh body at 1.55 (joint there); leg body frame at 0.85 with its joint at 1.1
  REQUIRE(hop.bodies[1].name == "thigh");
  CHECK(hop.bodies[0].pos[2] == Approx(1.75));
  CHECK(hop.bodies[1].pos[2] == Approx(-0.2));
  CHECK(hop.bodies[2].pos[2] == Approx(0.85 - 1.55));
  CHECK(hop.bodies[2].joints[0].pos[2] == Approx(0.25));
  // leg geom fromto 1.1 -> 0.6 is centred at 0.85, i.e. the leg frame origin
  CHECK(hop.bodies[2].geoms[0].pos[2] == Approx(0).margin(1e-12));
  CHECK(hop.bodies[2].geoms[0].half_length == Approx(0.25));
  // foot: body at x=0.065, geom from -0.13 to 0.26 at z=0.1
  CHECK(hop.bodies[4].pos[0] == Approx(0.065));
  CHECK(hop.bodies[4].geoms[0].pos[0] == Approx(0.065 - 0.065 + 0.0).margin(1e-12));
  CHECK(hop.bodies[4].joints[0].pos[0] == Approx(-0.065));
  // degrees to radians; root z ref kept in metres
  CHECK(hop.bodies[1].joints[0].range_lo == Approx(-150 * M_PI / 180));
  CHECK(hop.bodies[0].joints[1].ref == Approx(1.75));
  CHECK(hop.option.integrator == Integrator::RK4);
  CHECK(hop.motors[0].gear == 200);
  // Same world geometry as written: foot bottom at 0.1 - 0.06
  CHECK(lowest_point(hop) == Approx(0.04));

  // A local-coordinate model equivalent to a global one parses to the same description.
  const char* global = R"(<mujoco model="g"><compiler angle="degree" coordinate="global"/>
    <worldbody><body name="torso" pos="0 0 1">
      <joint type="slide" axis="1 0 0" pos="0 0 1"/><joint type="slide" axis="0 0 1" pos="0 0 1"/>
      <joint type="hinge" axis="0 1 0" pos="0 0 1"/>
      <geom type="capsule" fromto="0 0 1.2 0 0 0.8" size="0.05"/>
      <body name="leg" pos="0.1 0 0.8">
        <joint name="hip" type="hinge" axis="0 -1 0" pos="0.1 0 0.8" range="-90 0"/>
        <geom type="capsule" fromto="0.1 0 0.8 0.4 0 0.4" size="0.04"/>
      </body></body></worldbody>
    <actuator><motor joint="hip" gear="10" ctrlrange="-1 1" ctrllimited="true"/></actuator></mujoco>)";
  const char* local = R"(<mujoco model="g"><compiler angle="radian"/>
    <worldbody><body name="torso" pos="0 0 1">
      <joint type="slide" axis="1 0 0"/><joint type="slide" axis="0 0 1"/>
      <joint type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0.2 0 0 -0.2" size="0.05"/>
      <body name="leg" pos="0.1 0 -0.2">
        <joint name="hip" type="hinge" axis="0 -1 0" range="-1.5707963267948966 0"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 -0.4" size="0.04"/>
      </body></body></worldbody>
    <actuator><motor joint="hip" gear="10" ctrlrange="-1 1" ctrllimited="true"/></actuator></mujoco>)";
  Morphology a = parse_mjcf(global, "global.xml", "");
  Morphology b = parse_mjcf(local, "local.xml", "");
  a.source = b.source;
  require_same(a, b, 1e-12);
}

TEST_CASE("defaults, partial friction, fromto over quat, axisangle in degrees", "[mjcf]") {
  const Morphology w = family_template("walker");
  // default friction ".7 .1 .1", geom friction="0.9" overrides only the first value
  CHECK(w.bodies[0].geoms[0].friction[0] == Approx(0.9));
  CHECK(w.bodies[0].geoms[0].friction[1] == Approx(0.1));
  CHECK(w.bodies[0].geoms[0].conaffinity == 0);
  CHECK(w.floor.conaffinity == 1);
  CHECK(w.bodies[1].joints[0].armature == Approx(0.01));
  CHECK(w.bodies[1].joints[0].damping == Approx(0.1));
  CHECK(w.bodies[1].joints[0].limited);
  CHECK_FALSE(w.bodies[0].joints[0].limited);
  // actuators listed before the worldbody still bind
  REQUIRE(w.motors.size() == 6);
  CHECK(w.bodies[1].motor == 0);
  CHECK(w.motors[0].joint == "left1_joint");

  const Morphology h = family_template("humanoid");
  // lwaist has fromto along y and a quat: fromto decides the axis
  const Geom& lwaist = h.bodies[0].geoms[3];
  REQUIRE(lwaist.name == "lwaist");
  CHECK(quat_rotate(lwaist.quat, {0, 0, 1})[1] == Approx(1));
  CHECK(h.bodies[0].geoms[1].type == GeomType::Sphere);

  const Morphology c = family_template("cheetah");
  // head: axisangle="0 1 0 .87" with angle="radian"
  const Vec3 head_axis = quat_rotate(c.bodies[0].geoms[1].quat, {0, 0, 1});
  CHECK(head_axis[0] == Approx(std::sin(0.87)));
  CHECK(head_axis[2] == Approx(std::cos(0.87)));
  CHECK(c.option.timestep == Approx(0.01));
  CHECK(c.option.integrator == Integrator::Euler);
  CHECK(c.bodies[1].joints[0].stiffness == Approx(240));
  CHECK(c.motors[0].ctrllimited);

  // The same capsule tilted by axisangle in degrees, and by quat.
  const std::string base = R"(<mujoco><compiler angle="degree"/><worldbody><body name="torso">
    <joint type="slide" axis="1 0 0"/><joint type="slide" axis="0 0 1"/><joint type="hinge" axis="0 1 0"/>
    <geom type="capsule" size="0.1 0.3" ORIENT/></body></worldbody></mujoco>)";
  const auto with = [&](const std::string& o) {
    std::string s = base;
    s.replace(s.find("ORIENT"), 6, o);
    return parse_mjcf(s, "o.xml", "");
  };
  const Morphology d = with("axisangle=\"0 1 0 90\"");
  const Morphology q = with("quat=\"0.7071067811865476 0 0.7071067811865476 0\"");
  for (int k = 0; k < 9; ++k)
    CHECK(d.bodies[0].inertia[k] == Approx(q.bodies[0].inertia[k]).margin(1e-12));
  CHECK(d.bodies[0].inertia[0] < d.bodies[0].inertia[8]);  // long axis now along x
}

TEST_CASE("include files resolve relative to the including file", "[mjcf]") {
  const std::string dir =
      (std::filesystem::temp_directory_path() / "anymorph_test_include").string();
  std::filesystem::create_directories(dir + "/sub");
  {
    std::ofstream(dir + "/robot.xml") << R"(<mujoco model="inc"><include file="sub/body.xml"/>
      <actuator><motor joint="hip" gear="5"/></actuator></mujoco>)";
    std::ofstream(dir + "/sub/body.xml")
        << R"(<mujocoinclude><compiler angle="radian"/><include file="world.xml"/></mujocoinclude>)";
    std::ofstream(dir + "/sub/world.xml") << R"(<mujocoinclude><worldbody><body name="torso">
      <joint type="slide" axis="1 0 0"/><joint type="slide" axis="0 0 1"/><joint type="hinge" axis="0 1 0"/>
      <geom type="sphere" size="0.1"/>
      <body name="tail"><joint name="hip" axis="0 1 0"/><geom type="sphere" size="0.05"/></body>
      </body></worldbody></mujocoinclude>)";
  }
  const Morphology m = load_mjcf(dir + "/robot.xml");
  CHECK(m.bodies.size() == 2);
  CHECK(m.motors.size() == 1);
  CHECK(m.family == "custom");
  std::filesystem::remove_all(dir);
}

TEST_CASE("write_mjcf reads back to the same description", "[mjcf][roundtrip]") {
  std::vector<Morphology> all;
  for (const std::string& n : benchmark_names()) all.push_back(make_benchmark(n));
  for (Morphology& r : random_variants("humanoid", 3, 7)) all.push_back(std::move(r));
  for (Morphology& r : length_variants(make_benchmark("walker_4_main"), 2, 3))
    all.push_back(std::move(r));
  all.push_back(parse_mjcf(kMinimal, "mini.xml", ""));
  for (const Morphology& m : all) {
    INFO(m.name);
    const std::string text = write_mjcf(m);
    Morphology back = parse_mjcf(text, m.name + ".xml", "");
    back.source = m.source;
    require_same(back, m, 1e-9);
    CHECK(back.base == m.base);
    // and the text is a fixed point
    CHECK(write_mjcf(back) == text);
  }
}

TEST_CASE("minimal model: defaults of MuJoCo", "[mjcf]") {
  const Morphology m = parse_mjcf(kMinimal, "mini.xml", "");
  CHECK(m.name == "mini");
  CHECK(m.family == "custom");
  CHECK(m.bodies[1].joints[0].limited);  // range given, limited="auto"
  CHECK_FALSE(m.bodies[0].joints[0].limited);
  CHECK(m.bodies[1].geoms[0].density == 1000);
  CHECK(m.bodies[1].geoms[0].friction[0] == 1);
  CHECK(m.option.timestep == Approx(0.002));
  CHECK(m.motors[0].gear == 50);
  CHECK_FALSE(m.motors[0].ctrllimited);
  CHECK(m.bodies[1].mass == Approx(1000 * M_PI * 0.04 * 0.04 * (0.5 + 4.0 / 3 * 0.04)));
}
