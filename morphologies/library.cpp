#include "morphologies/library.h"

#include <algorithm>
#include <filesystem>
#include <map>
#include <random>
#include <set>

#include "core/rng.h"
#include "morphologies/geometry.h"
#include "morphologies/mjcf.h"
#include "morphologies/templates.h"

namespace anymorph::morph {
namespace {

struct FamilyInfo {
  std::string family;
  std::string template_name;
  // Limb type (0..3, -1 = all zeros) by template body name (docs/benchmark.md, Observations).
  // Hopper's lower_leg is a second "leg" segment.
  std::map<std::string, int> limb_type;
};

const std::vector<FamilyInfo>& families() {
  static const std::vector<FamilyInfo> f = {
      {"cheetah",
       "cheetah_7_full",
       {{"torso", 0},
        {"bthigh", 1},
        {"bshin", 2},
        {"bfoot", 3},
        {"fthigh", 1},
        {"fshin", 2},
        {"ffoot", 3}}},
      {"walker",
       "walker_7_main",
       {{"torso", 0},
        {"left1", 1},
        {"left2", 2},
        {"left3", 3},
        {"right1", 1},
        {"right2", 2},
        {"right3", 3}}},
      {"humanoid",
       "humanoid_2d_9_full",
       {{"torso", -1},
        {"right_thigh", 0},
        {"right_shin", 1},
        {"left_thigh", 0},
        {"left_shin", 1},
        {"right_upper_arm", 2},
        {"right_lower_arm", 3},
        {"left_upper_arm", 2},
        {"left_lower_arm", 3}}},
      {"hopper",
       "hopper_5",
       {{"torso", 0}, {"thigh", 1}, {"leg", 2}, {"lower_leg", 2}, {"foot", 3}}},
  };
  return f;
}

const FamilyInfo& family_info(const std::string& family) {
  for (const FamilyInfo& f : families())
    if (f.family == family) return f;
  throw Error("unknown family '" + family + "' (families: cheetah, walker, humanoid, hopper)");
}

// Gives every body/motor its template index and limb type relative to template `t`; returns false
// (leaving m untouched) if m does not fit the template.
bool tag_with(Morphology& m, const FamilyInfo& f, const Morphology& t) {
  if (m.bodies.empty() || m.bodies[0].name != t.bodies[0].name) return false;
  std::vector<int> body_idx, motor_idx(m.motors.size(), -1);
  for (const Body& b : m.bodies) {
    int found = -1;
    for (size_t i = 0; i < t.bodies.size(); ++i)
      if (t.bodies[i].name == b.name) found = static_cast<int>(i);
    if (found < 0) return false;
    body_idx.push_back(found);
    if (b.motor >= 0) {
      const int tm = t.bodies[static_cast<size_t>(found)].motor;
      if (tm < 0) return false;
      motor_idx[static_cast<size_t>(b.motor)] = tm;
    }
  }
  for (size_t i = 0; i < m.bodies.size(); ++i) {
    m.bodies[i].template_index = body_idx[i];
    m.bodies[i].limb_type = f.limb_type.at(m.bodies[i].name);
  }
  for (size_t k = 0; k < m.motors.size(); ++k) m.motors[k].template_index = motor_idx[k];
  m.family = f.family;
  return true;
}

void tag_custom(Morphology& m) {
  m.family = "custom";
  for (size_t i = 0; i < m.bodies.size(); ++i) {
    m.bodies[i].template_index = static_cast<int>(i);
    m.bodies[i].limb_type = -1;
  }
  for (size_t k = 0; k < m.motors.size(); ++k) m.motors[k].template_index = static_cast<int>(k);
}

std::map<std::string, Morphology> parse_templates() {
  std::map<std::string, Morphology> out;
  for (const FamilyInfo& f : families()) {
    const std::string& xml = template_xml(f.template_name);
    Morphology m = read_mjcf(xml, f.template_name + ".xml", "");
    m.name = f.template_name;
    m.source = "template " + f.template_name;
    tag_custom(m);
    if (!tag_with(m, f, m)) throw Error("internal: template " + f.template_name + " untaggable");
    out.emplace(f.family, std::move(m));
  }
  return out;
}

Operation prune_op(const std::string& b) {
  return {Operation::Kind::Prune, b, 1};
}
Operation splice_op(const std::string& b) {
  return {Operation::Kind::Splice, b, 1};
}

std::vector<Recipe> build_recipes() {
  std::vector<Recipe> r;
  const auto add = [&](const std::string& name, const std::string& tmpl,
                       std::vector<Operation> ops) {
    r.push_back({name, tmpl, std::move(ops)});
  };
  const auto prunes = [&](const std::string& name, const std::string& tmpl,
                          std::initializer_list<const char*> bodies) {
    std::vector<Operation> ops;
    for (const char* b : bodies) ops.push_back(prune_op(b));
    add(name, tmpl, ops);
  };
  for (const std::string& t : template_names()) add(t, t, std::vector<Operation>{});
  const std::string c = "cheetah_7_full", w = "walker_7_main", h = "humanoid_2d_9_full";
  prunes("cheetah_2_back", c, {"bshin", "fthigh"});
  prunes("cheetah_2_front", c, {"bthigh", "fshin"});
  prunes("cheetah_3_back", c, {"bfoot", "fthigh"});
  prunes("cheetah_3_balanced", c, {"bshin", "fshin"});
  prunes("cheetah_3_front", c, {"bthigh", "ffoot"});
  prunes("cheetah_4_allback", c, {"fthigh"});
  prunes("cheetah_4_allfront", c, {"bthigh"});
  prunes("cheetah_4_back", c, {"bfoot", "fshin"});
  prunes("cheetah_4_front", c, {"bshin", "ffoot"});
  prunes("cheetah_5_back", c, {"fshin"});
  prunes("cheetah_5_balanced", c, {"bfoot", "ffoot"});
  prunes("cheetah_5_front", c, {"bshin"});
  prunes("cheetah_6_back", c, {"ffoot"});
  prunes("cheetah_6_front", c, {"bfoot"});
  prunes("walker_2_main", w, {"left2", "right1"});
  prunes("walker_3_main", w, {"left2", "right2"});
  prunes("walker_4_main", w, {"left3", "right2"});
  prunes("walker_5_main", w, {"left3", "right3"});
  prunes("walker_6_main", w, {"right3"});
  prunes("humanoid_2d_7_left_arm", h, {"left_upper_arm"});
  prunes("humanoid_2d_7_right_arm", h, {"right_upper_arm"});
  prunes("humanoid_2d_7_left_leg", h, {"left_thigh"});
  prunes("humanoid_2d_7_right_leg", h, {"right_thigh"});
  prunes("humanoid_2d_7_lower_arms", h, {"left_lower_arm", "right_lower_arm"});
  prunes("humanoid_2d_8_left_knee", h, {"left_shin"});
  prunes("humanoid_2d_8_right_knee", h, {"right_shin"});
  add("hopper_4", "hopper_5", {splice_op("lower_leg")});
  add("hopper_3", "hopper_5", {splice_op("leg"), splice_op("lower_leg")});
  return r;
}

using core::uniform01;  // identical on every standard library (core/rng.h)

bool looks_like_path(const std::string& s) {
  return s.find('/') != std::string::npos ||
         (s.size() > 4 && s.compare(s.size() - 4, 4, ".xml") == 0);
}

}  // namespace

const std::vector<std::string>& family_names() {
  static const std::vector<std::string> f = {"cheetah", "walker", "humanoid", "hopper", "custom"};
  return f;
}

const std::vector<std::string>& template_names() {
  static const std::vector<std::string> t = {"cheetah_7_full", "walker_7_main",
                                             "humanoid_2d_9_full", "hopper_5"};
  return t;
}

const std::string& template_xml(const std::string& template_name) {
  for (const detail::EmbeddedTemplate& t : detail::embedded_templates())
    if (t.name == template_name) return t.xml;
  throw Error("unknown template '" + template_name +
              "' (templates: cheetah_7_full, walker_7_main, humanoid_2d_9_full, hopper_5)");
}

const Morphology& family_template(const std::string& family) {
  static const std::map<std::string, Morphology> templates = parse_templates();
  family_info(family);  // a clear error for an unknown family
  return templates.at(family);
}

void identify_family(Morphology& m) {
  std::vector<const FamilyInfo*> matches;
  for (const FamilyInfo& f : families()) {
    Morphology probe = m;
    if (tag_with(probe, f, family_template(f.family))) matches.push_back(&f);
  }
  if (matches.size() == 1) {
    tag_with(m, *matches[0], family_template(matches[0]->family));
  } else {
    tag_custom(m);
  }
}

const std::vector<Recipe>& benchmark_recipes() {
  static const std::vector<Recipe> r = build_recipes();
  return r;
}

std::vector<std::string> benchmark_names() {
  std::vector<std::string> out;
  for (const Recipe& r : benchmark_recipes()) out.push_back(r.name);
  return out;
}

Morphology make_variant(const std::string& template_name, const std::vector<Operation>& ops,
                        const std::string& name) {
  const FamilyInfo* fi = nullptr;
  for (const FamilyInfo& f : families())
    if (f.template_name == template_name) fi = &f;
  if (!fi) template_xml(template_name);  // throws the unknown-template error
  Morphology m = apply_operations(family_template(fi->family), ops);
  if (m.motors.empty())
    throw Error(name + ": the operations leave no motor (" + describe(ops) + ")");
  m.name = name;
  m.source = ops.empty() ? "template " + template_name : template_name + ": " + describe(ops);
  return m;
}

Morphology make_benchmark(const std::string& name) {
  for (const Recipe& r : benchmark_recipes())
    if (r.name == name) return make_variant(r.template_name, r.ops, r.name);
  std::string list;
  for (const Recipe& r : benchmark_recipes()) list += (list.empty() ? "" : ", ") + r.name;
  throw Error("unknown morphology '" + name + "' (benchmark names: " + list +
              "; or give a path to an MJCF file)");
}

Morphology resolve_morphology(const std::string& name_or_path) {
  if (!looks_like_path(name_or_path)) {
    const std::vector<std::string> names = benchmark_names();
    if (std::find(names.begin(), names.end(), name_or_path) != names.end())
      return make_benchmark(name_or_path);
    if (!std::filesystem::exists(name_or_path)) return make_benchmark(name_or_path);
  }
  return load_mjcf(name_or_path);
}

Morphology load_mjcf(const std::string& path) {
  Morphology m = read_mjcf_file(path);
  identify_family(m);
  return m;
}

Morphology parse_mjcf(const std::string& xml_text, const std::string& source_name,
                      const std::string& base_dir) {
  Morphology m = read_mjcf(xml_text, source_name, base_dir);
  identify_family(m);
  return m;
}

std::vector<Morphology> random_variants(const std::string& family, int count, uint64_t seed) {
  const FamilyInfo& f = family_info(family);
  if (count < 1 || count > 100000) throw Error("random: count must be in 1..100000");
  const Morphology& t = family_template(family);
  const double floor_z = lowest_point(t);
  std::mt19937_64 rng(seed);
  std::vector<Morphology> out;
  std::set<std::string> names;
  for (int k = 0; k < count; ++k) {
    const std::string name = family + "_rand" + std::to_string(seed) + "_" + std::to_string(k);
    Morphology m;
    for (int attempt = 0;; ++attempt) {
      if (attempt == 1000) throw Error("random: could not draw a variant with a motor");
      // Structure: each limb (pre-order) is kept, pruned (with its subtree) or spliced out.
      std::vector<Operation> ops;
      std::set<std::string> gone;
      for (size_t i = 1; i < t.bodies.size(); ++i) {
        const Body& b = t.bodies[i];
        bool ancestor_gone = false;
        for (int p = b.parent; p > 0; p = t.bodies[static_cast<size_t>(p)].parent)
          if (gone.count(t.bodies[static_cast<size_t>(p)].name)) {
            // A spliced ancestor keeps its subtree; only a pruned one removes it.
            ancestor_gone = true;
          }
        const double u = uniform01(rng);
        if (ancestor_gone) continue;
        bool has_child = false;
        for (const Body& c : t.bodies)
          if (c.parent == static_cast<int>(i)) has_child = true;
        if (u < 0.2) {
          ops.push_back(prune_op(b.name));
          gone.insert(b.name);
        } else if (u < 0.3 && has_child) {
          ops.push_back(splice_op(b.name));
        }
      }
      Morphology s = apply_operations(t, ops);
      if (s.motors.empty()) continue;
      // Lengths: every kept limb scaled about its joint.
      for (size_t i = 1; i < s.bodies.size(); ++i) {
        const double factor = 0.8 + 0.4 * uniform01(rng);
        const std::string b = s.bodies[i].name;
        ops.push_back({Operation::Kind::Scale, b, factor});
        s = scale_limb(s, b, factor);
      }
      m = place_lowest_point(s, floor_z);
      m.source = f.template_name + ": " + describe(ops) + ", then lowest point at template's";
      break;
    }
    m.name = name;
    if (!names.insert(name).second) throw Error("random: duplicate name " + name);
    out.push_back(std::move(m));
  }
  return out;
}

void record_base(Morphology& v, const Morphology& from) {
  bool same = v.bodies.size() == from.bodies.size();
  for (size_t i = 0; same && i < v.bodies.size(); ++i)
    same = v.bodies[i].name == from.bodies[i].name;
  const std::vector<std::string> names = benchmark_names();
  const bool benchmark_body = std::find(names.begin(), names.end(), from.name) != names.end();
  v.base = !same ? "" : !from.base.empty() ? from.base : benchmark_body ? from.name : "";
}

std::vector<Morphology> length_variants(const Morphology& m, int count, uint64_t seed,
                                        double spread) {
  if (count < 1 || count > 100000) throw Error("lengths: count must be in 1..100000");
  if (!(spread > 0 && spread < 0.9)) throw Error("lengths: spread must be in (0, 0.9)");
  if (m.bodies.size() < 2) throw Error("lengths: " + m.name + " has no limb to scale");
  const double floor_z = lowest_point(m);
  std::mt19937_64 rng(seed);
  std::vector<Morphology> out;
  for (int k = 0; k < count; ++k) {
    std::vector<Operation> ops;
    Morphology s = m;
    for (size_t i = 1; i < m.bodies.size(); ++i) {
      const double factor = 1 - spread + 2 * spread * uniform01(rng);
      ops.push_back({Operation::Kind::Scale, m.bodies[i].name, factor});
      s = scale_limb(s, m.bodies[i].name, factor);
    }
    Morphology v = place_lowest_point(s, floor_z);
    v.name = m.name + "_len" + std::to_string(seed) + "_" + std::to_string(k);
    v.source = m.name + ": " + describe(ops) + ", then lowest point at " + m.name + "'s";
    record_base(v, m);
    out.push_back(std::move(v));
  }
  return out;
}

int LimbView::max_children() const {
  return children.empty() ? 0 : *std::max_element(children.begin(), children.end());
}

LimbView limb_view(const Morphology& m) {
  LimbView v;
  const int nb = static_cast<int>(m.bodies.size());
  v.children.assign(nb, 0);
  for (int b = 0; b < nb; ++b) {
    const int p = m.bodies[b].parent;
    if ((b == 0) != (p < 0) || p >= b)
      throw Error(m.name + ": body '" + m.bodies[b].name + "' is out of pre-order (parent " +
                  std::to_string(p) + ")");
    v.parent.push_back(p);
    if (p >= 0) ++v.children[p];
  }
  // Motors in template order, as sim::compile_model orders the action.
  std::vector<int> order(m.motors.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return m.motors[a].template_index < m.motors[b].template_index;
  });
  for (int i : order) {
    int body = -1;
    for (int b = 1; b < nb; ++b)
      if (!m.bodies[b].joints.empty() && m.bodies[b].joints[0].name == m.motors[i].joint) body = b;
    if (body < 0)
      throw Error(m.name + ": motor '" + m.motors[i].name + "' drives '" + m.motors[i].joint +
                  "', which is not a non-root body's hinge");
    v.motor_body.push_back(body);
  }
  return v;
}

int max_children(const std::vector<Morphology>& ms) {
  int c = 0;
  for (const auto& m : ms) c = std::max(c, limb_view(m).max_children());
  return c;
}

}  // namespace anymorph::morph
