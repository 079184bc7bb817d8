// The benchmark library: the 32 recipes, prune/splice geometry, tasks, tokens, resolution and
// random variants.
#include <catch2/catch.hpp>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "morphologies/geometry.h"
#include "morphologies/library.h"
#include "morphologies/mjcf.h"
#include "morphologies/tasks.h"
#include "morphologies/tokens.h"

using namespace anymorph::morph;

namespace {

int bodies_in_name(const std::string& name) {
  // the number after the family prefix, e.g. humanoid_2d_7_left_arm -> 7, hopper_3 -> 3
  std::string s = name;
  if (s.rfind("humanoid_2d_", 0) == 0)
    s = s.substr(12);
  else
    s = s.substr(s.find('_') + 1);
  return std::stoi(s);
}

std::set<std::string> body_names(const Morphology& m) {
  std::set<std::string> s;
  for (const Body& b : m.bodies) s.insert(b.name);
  return s;
}

}  // namespace

TEST_CASE("32 benchmark morphologies with the bodies their names promise", "[library]") {
  const std::vector<std::string> names = benchmark_names();
  REQUIRE(names.size() == 32);
  REQUIRE(std::set<std::string>(names.begin(), names.end()).size() == 32);
  for (const std::string& n : names) {
    INFO(n);
    const Morphology m = make_benchmark(n);
    CHECK(m.name == n);
    CHECK(static_cast<int>(m.bodies.size()) == bodies_in_name(n));
    CHECK(m.motors.size() == m.bodies.size() - 1);  // every limb keeps its motor
    CHECK(m.bodies[0].name == "torso");
    CHECK(m.family == n.substr(0, n.find('_')));
    for (size_t i = 1; i < m.bodies.size(); ++i) {
      CHECK(m.bodies[i].parent >= 0);
      CHECK(m.bodies[i].parent < static_cast<int>(i));  // pre-order
      REQUIRE(m.bodies[i].motor >= 0);
      CHECK(m.motors[static_cast<size_t>(m.bodies[i].motor)].joint == m.bodies[i].joints[0].name);
    }
    // The family identified from the body names alone agrees with the recipe.
    Morphology again = m;
    identify_family(again);
    CHECK(again.family == m.family);
  }
}

TEST_CASE("prune removes the subtree and its motors", "[library][variants]") {
  const Morphology c = make_benchmark("cheetah_3_balanced");  // prune bshin, fshin
  CHECK(body_names(c) == std::set<std::string>{"torso", "bthigh", "fthigh"});
  REQUIRE(c.motors.size() == 2);
  CHECK(c.motors[0].joint == "bthigh");
  CHECK(c.motors[1].joint == "fthigh");
  CHECK(c.motors[1].template_index == 3);
  CHECK(c.motors[1].gear == 120);
  // Kept limbs keep their pose and inertia.
  const Morphology& t = family_template("cheetah");
  CHECK(c.bodies[2].pos == t.bodies[4].pos);
  CHECK(c.bodies[2].inertia == t.bodies[4].inertia);
  CHECK(total_mass(c) == Approx(9.457333 + 2.335527 + 2.175984).epsilon(1e-4));
  CHECK_THROWS_WITH(prune(t, "tail"), Catch::Contains("no body named 'tail'"));
  CHECK_THROWS_WITH(prune(t, "torso"), Catch::Contains("cannot prune the root"));
  CHECK_THROWS_WITH(splice(t, "ffoot"), Catch::Contains("no child"));
  CHECK_THROWS_WITH(splice(t, "torso"), Catch::Contains("cannot splice the root"));
}

TEST_CASE("splice keeps the foot on the ground and lowers the rest", "[library][variants]") {
  const Morphology h5 = make_benchmark("hopper_5");
  const Morphology h4 = make_benchmark("hopper_4");
  const Morphology h3 = make_benchmark("hopper_3");
  CHECK(body_names(h4) == std::set<std::string>{"torso", "thigh", "leg", "foot"});
  CHECK(body_names(h3) == std::set<std::string>{"torso", "thigh", "foot"});
  CHECK(lowest_point(h4) == Approx(lowest_point(h5)).margin(1e-12));
  CHECK(lowest_point(h3) == Approx(lowest_point(h5)).margin(1e-12));
  CHECK(h4.bodies[0].pos[2] == Approx(1.25));  // 0.5 m segment removed
  CHECK(h3.bodies[0].pos[2] == Approx(0.75));
  CHECK(h4.bodies[0].joints[1].ref == Approx(1.25));
  // The foot hangs from the leg's lower end: its joint anchor sits where the leg ended.
  const std::vector<Pose> w = body_world_poses(h4);
  const size_t foot = static_cast<size_t>(body_index(h4, "foot"));
  const size_t leg = static_cast<size_t>(body_index(h4, "leg"));
  CHECK(h4.bodies[foot].parent == static_cast<int>(leg));
  const Vec3 anchor = add(w[foot].pos, quat_rotate(w[foot].quat, h4.bodies[foot].joints[0].pos));
  CHECK(anchor[2] == Approx(0.1));
  const Geom& lg = h4.bodies[leg].geoms[0];
  CHECK(w[leg].pos[2] + lg.pos[2] - lg.half_length == Approx(0.1));
  // The benchmark's own hopper_4 file: thigh capsule from z 1.05 to 0.6, leg from 0.6 to 0.1.
  const auto z_span = [&](const char* body) {
    const size_t i = static_cast<size_t>(body_index(h4, body));
    const Geom& g = h4.bodies[i].geoms[0];
    const Vec3 c = add(w[i].pos, quat_rotate(w[i].quat, g.pos));
    const double dz = quat_rotate(quat_mul(w[i].quat, g.quat), {0, 0, 1})[2] * g.half_length;
    return std::pair{std::max(c[2] + dz, c[2] - dz), std::min(c[2] + dz, c[2] - dz)};
  };
  CHECK(z_span("thigh").first == Approx(1.05));
  CHECK(z_span("thigh").second == Approx(0.6));
  CHECK(z_span("leg").first == Approx(0.6));
  CHECK(z_span("leg").second == Approx(0.1));
  CHECK(h4.motors.size() == 3);
  CHECK(h4.motors[2].joint == "foot_joint");
  CHECK(h4.motors[2].template_index == 3);
  // A tilted segment: the child's anchor lands on the removed body's anchor.
  const Morphology& c = family_template("cheetah");
  const Morphology s = splice(c, "bshin");
  const std::vector<Pose> cw = body_world_poses(c);
  const std::vector<Pose> sw = body_world_poses(s);
  const auto anchor_of = [](const Morphology& m, const std::vector<Pose>& p, const char* n) {
    const size_t i = static_cast<size_t>(body_index(m, n));
    return add(p[i].pos, quat_rotate(p[i].quat, m.bodies[i].joints[0].pos));
  };
  const Vec3 before = anchor_of(c, cw, "bshin");
  const Vec3 dropped = sub(anchor_of(c, cw, "bshin"), anchor_of(c, cw, "bfoot"));
  const Vec3 after = anchor_of(s, sw, "bfoot");
  CHECK(after[0] == Approx(before[0]));
  CHECK(after[2] == Approx(before[2] - dropped[2]));
  CHECK(lowest_point(s) <= lowest_point(c) + 1e-12);
}

TEST_CASE("tasks: counts and disjoint splits", "[library][tasks]") {
  const std::vector<std::pair<std::string, std::pair<size_t, size_t>>> want = {
      {"cheetahs", {12, 3}},
      {"walkers", {4, 2}},
      {"humanoids", {6, 2}},
      {"hoppers", {3, 0}},
      {"walker_humanoids", {10, 4}},
      {"walker_humanoid_hoppers", {13, 4}},
      {"cheetah_walker_humanoids", {22, 7}},
      {"cheetah_walker_humanoid_hoppers", {25, 7}}};
  REQUIRE(task_names().size() == 8);
  const std::vector<std::string> all = benchmark_names();
  for (const auto& [name, counts] : want) {
    INFO(name);
    const Task& t = find_task(name);
    CHECK(t.train.size() == counts.first);
    CHECK(t.test.size() == counts.second);
    std::set<std::string> train(t.train.begin(), t.train.end());
    CHECK(train.size() == t.train.size());
    for (const std::string& x : t.test) CHECK(train.count(x) == 0);
    for (const std::string& x : t.train) CHECK(std::count(all.begin(), all.end(), x) == 1);
    for (const std::string& x : t.test) CHECK(std::count(all.begin(), all.end(), x) == 1);
  }
  // every cheetah is in the cheetahs task
  const Task& c = find_task("cheetahs");
  CHECK(c.train.size() + c.test.size() == 15);
  CHECK_THROWS_WITH(find_task("ants"), Catch::Contains("unknown task 'ants'") &&
                                           Catch::Contains("cheetah_walker_humanoid_hoppers"));
}

TEST_CASE("tokens: limbs keep their tokens, families never share", "[library][tokens]") {
  std::map<std::string, std::map<std::string, std::vector<int>>> obs_by_limb;  // family/limb
  std::map<std::string, std::map<std::string, int>> act_by_limb;
  std::map<int, std::string> family_of_obs, family_of_act;
  for (const std::string& n : benchmark_names()) {
    const Morphology m = make_benchmark(n);
    const std::vector<int> obs = observation_tokens(m);
    const std::vector<int> act = action_tokens(m);
    REQUIRE(static_cast<int>(obs.size()) == observation_size(m));
    REQUIRE(static_cast<int>(act.size()) == action_size(m));
    for (size_t b = 0; b < m.bodies.size(); ++b) {
      std::vector<int> mine(obs.begin() + static_cast<long>(b) * kObsPerBody,
                            obs.begin() + static_cast<long>(b + 1) * kObsPerBody);
      auto [it, fresh] = obs_by_limb[m.family].emplace(m.bodies[b].name, mine);
      INFO(n << " " << m.bodies[b].name);
      CHECK(it->second == mine);
      for (int tok : mine) {
        auto [f, f_new] = family_of_obs.emplace(tok, m.family);
        CHECK(f->second == m.family);
        CHECK(tok >= 0);
        CHECK(tok < obs_vocab_size());
      }
    }
    for (size_t k = 0; k < m.motors.size(); ++k) {
      auto [it, fresh] = act_by_limb[m.family].emplace(m.motors[k].joint, act[k]);
      CHECK(it->second == act[k]);
      auto [f, f_new] = family_of_act.emplace(act[k], m.family);
      CHECK(f->second == m.family);
      CHECK(act[k] < act_vocab_size());
    }
  }
  // 7+7+9+5 template bodies, 6+6+8+4 motors
  CHECK(family_of_obs.size() == 19 * 28);
  CHECK(family_of_act.size() == 24);
  CHECK(obs_token_offset("walker") == 133);
  CHECK(obs_token_offset("custom") == 532);
  CHECK(act_token_offset("hopper") == 20);
  // limb types per section 5
  const Morphology h = family_template("humanoid");
  CHECK(h.bodies[0].limb_type == -1);
  CHECK(h.bodies[body_index(h, "left_lower_arm")].limb_type == 3);
  const Morphology hop = family_template("hopper");
  CHECK(hop.bodies[body_index(hop, "foot")].limb_type == 3);
}

TEST_CASE("custom robots get their own token range, capped", "[library][tokens]") {
  std::string xml = R"(<mujoco model="snake"><compiler angle="radian"/><worldbody>
    <body name="head"><joint type="slide" axis="1 0 0"/><joint type="slide" axis="0 0 1"/>
    <joint type="hinge" axis="0 1 0"/><geom type="sphere" size="0.1"/>)";
  std::string tail, motors;
  for (int i = 0; i < 40; ++i) {
    xml += "<body name=\"s" + std::to_string(i) + "\" pos=\"0.2 0 0\"><joint name=\"j" +
           std::to_string(i) + "\" axis=\"0 1 0\"/><geom type=\"sphere\" size=\"0.1\"/>";
    tail += "</body>";
    motors += "<motor joint=\"j" + std::to_string(i) + "\"/>";
  }
  const Morphology big =
      parse_mjcf(xml + tail + "</body></worldbody><actuator>" + motors + "</actuator></mujoco>",
                 "snake.xml", "");
  CHECK(big.family == "custom");
  CHECK_THROWS_WITH(observation_tokens(big), Catch::Contains("at most 32 bodies"));
  Morphology small = prune(big, "s5");
  const std::vector<int> obs = observation_tokens(small);
  CHECK(obs.front() == 532);
  CHECK(obs.back() == 532 + 19 * 6 - 1);
  CHECK(action_tokens(small).back() == 24 + 4);
}

TEST_CASE("resolve_morphology takes names and MJCF paths", "[library]") {
  CHECK(resolve_morphology("walker_3_main").bodies.size() == 3);
  CHECK_THROWS_WITH(resolve_morphology("walker_9_main"),
                    Catch::Contains("unknown morphology 'walker_9_main'"));
  CHECK_THROWS_WITH(resolve_morphology("/no/such/robot.xml"), Catch::Contains("cannot open"));
  // A user file whose bodies are a subset of a template belongs to that family.
  const auto path = std::filesystem::temp_directory_path() / "anymorph_test_walker.xml";
  Morphology v = prune(family_template("walker"), "left1");
  v.name = "my_walker";
  std::ofstream(path) << write_mjcf(v);
  const Morphology back = resolve_morphology(path.string());
  CHECK(back.family == "walker");
  CHECK(back.name == "my_walker");
  CHECK(observation_tokens(back) == observation_tokens(v));
  std::filesystem::remove(path);
}

TEST_CASE("random variants are valid, unique and reproducible", "[library][random]") {
  const std::vector<Morphology> a = random_variants("cheetah", 100, 1);
  const std::vector<Morphology> b = random_variants("cheetah", 100, 1);
  const std::vector<Morphology> c = random_variants("cheetah", 100, 2);
  const double floor_z = lowest_point(family_template("cheetah"));
  std::set<std::string> names;
  int differ = 0;
  for (size_t k = 0; k < a.size(); ++k) {
    INFO(a[k].name << ": " << a[k].source);
    CHECK(names.insert(a[k].name).second);
    CHECK(!a[k].motors.empty());
    CHECK(a[k].family == "cheetah");
    CHECK(write_mjcf(a[k]) == write_mjcf(b[k]));
    differ += write_mjcf(a[k]) != write_mjcf(c[k]);
    CHECK(lowest_point(a[k]) == Approx(floor_z).margin(1e-9));
    observation_tokens(a[k]);
  }
  CHECK(differ > 90);
  CHECK_THROWS_WITH(random_variants("spider", 1, 1), Catch::Contains("unknown family"));
}

TEST_CASE("length variants keep the structure, stay within the spread and are reproducible",
          "[library][random]") {
  const Morphology m = make_benchmark("walker_5_main");
  const std::vector<Morphology> a = length_variants(m, 20, 4, 0.2);
  const std::vector<Morphology> b = length_variants(m, 20, 4, 0.2);
  const std::vector<Morphology> c = length_variants(m, 20, 5, 0.2);
  int differ = 0;
  for (size_t k = 0; k < a.size(); ++k) {
    INFO(a[k].name << ": " << a[k].source);
    CHECK(a[k].name == "walker_5_main_len4_" + std::to_string(k));
    CHECK(a[k].family == "walker");
    REQUIRE(a[k].bodies.size() == m.bodies.size());
    for (size_t i = 0; i < m.bodies.size(); ++i) CHECK(a[k].bodies[i].name == m.bodies[i].name);
    CHECK(observation_tokens(a[k]) == observation_tokens(m));
    CHECK(a[k].motors.size() == m.motors.size());
    CHECK(lowest_point(a[k]) == Approx(lowest_point(m)).margin(1e-9));
    CHECK(write_mjcf(a[k]) == write_mjcf(b[k]));
    CHECK(write_mjcf(a[k]) != write_mjcf(m));
    differ += write_mjcf(a[k]) != write_mjcf(c[k]);
    // One factor per limb, each in [0.8, 1.2], read back from the recorded operations.
    std::istringstream ops(a[k].source.substr(a[k].source.find(':') + 1));
    std::string word, body;
    double factor = 0;
    int scaled = 0;
    while (ops >> word && word == "scale" && ops >> body >> factor) {
      CHECK(factor >= 0.8);
      CHECK(factor <= 1.2);
      ++scaled;
      ops >> std::ws;
      if (ops.peek() == ',') ops.get();
    }
    CHECK(scaled == int(m.bodies.size()) - 1);
  }
  CHECK(differ == 20);
  // Each records the benchmark body it came from, and a variant of a variant keeps it.
  CHECK(a[0].base == "walker_5_main");
  CHECK(length_variants(a[0], 1, 9)[0].base == "walker_5_main");
  CHECK(length_variants(random_variants("walker", 1, 2)[0], 1, 9)[0].base.empty());
  // Cutting a limb off a variant changes its structure, and the base goes.
  Morphology cut = apply_operations(a[0], {{Operation::Kind::Prune, "left2", 1}});
  record_base(cut, a[0]);
  CHECK(cut.base.empty());
  Morphology scaled = apply_operations(m, {{Operation::Kind::Scale, "left2", 1.1}});
  record_base(scaled, m);
  CHECK(scaled.base == "walker_5_main");
  CHECK(m.base.empty());
  CHECK_THROWS_WITH(length_variants(m, 0, 1), Catch::Contains("count"));
  CHECK_THROWS_WITH(length_variants(m, 1, 1, 0.95), Catch::Contains("spread"));
}
