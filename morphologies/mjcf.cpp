#include "morphologies/mjcf.h"

#include <tinyxml2.h>

#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <numbers>
#include <optional>
#include <sstream>
#include <vector>

#include "morphologies/geometry.h"

namespace anymorph::morph {
namespace {

using tinyxml2::XMLDocument;
using tinyxml2::XMLElement;

// An attribute value together with the element it was written on (the element itself or a
// <default> entry), so that a bad value is reported at the line where it was typed.
struct AttrSrc {
  std::string value;
  const XMLElement* el = nullptr;
};

struct DefaultClass {
  std::string parent;                                          // empty for "main"
  std::map<std::string, std::map<std::string, AttrSrc>> tags;  // tag -> attribute -> value
};

constexpr int kMaxIncludeDepth = 16;
// <custom><text name=kBaseText data="walker_4_main"/></custom>: Morphology::base, kept in a form
// MuJoCo also reads (and ignores).
constexpr const char* kBaseText = "anymorph_base";
constexpr double kDegree = std::numbers::pi / 180.0;

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot open file");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

class Parser {
 public:
  Parser(std::string source_name, std::string base_dir)
      : source_name_(std::move(source_name)), base_dir_(std::move(base_dir)) {}

  Morphology parse(const std::string& text);

 private:
  const XMLDocument& load_doc(const std::string& text, const std::string& name,
                              const std::string& dir);
  std::vector<const XMLElement*> children(const XMLElement* el, int depth = 0);
  std::string where(const XMLElement* el) const;
  [[noreturn]] void fail(const XMLElement* el, const std::string& msg) const {
    throw Error(where(el) + ": " + msg);
  }

  // Attribute lookup through element -> class -> parent classes -> main.
  std::vector<AttrSrc> layers(const XMLElement* el, const std::string& tag, const std::string& cls,
                              const char* attr) const;
  std::optional<AttrSrc> attr(const XMLElement* el, const std::string& tag, const std::string& cls,
                              const char* name) const;
  std::vector<double> numbers(const AttrSrc& a, const char* name, size_t min_n, size_t max_n) const;
  double scalar(const XMLElement* el, const std::string& tag, const std::string& cls,
                const char* name, double def) const;
  int integer(const XMLElement* el, const std::string& tag, const std::string& cls,
              const char* name, int def) const;
  std::optional<std::vector<double>> vec(const XMLElement* el, const std::string& tag,
                                         const std::string& cls, const char* name, size_t n) const;
  void vec_partial(const XMLElement* el, const std::string& tag, const std::string& cls,
                   const char* name, double* dst, size_t n) const;
  // "true"/"false"/"auto" -> 1/0/-1
  int tristate(const XMLElement* el, const std::string& tag, const std::string& cls,
               const char* name) const;
  std::string keyword(const XMLElement* el, const std::string& tag, const std::string& cls,
                      const char* name, const std::string& def,
                      const std::vector<std::string>& allowed) const;
  std::string element_class(const XMLElement* el, const std::string& inherited) const;
  std::optional<Quat> orientation(const XMLElement* el, const std::string& tag,
                                  const std::string& cls) const;

  void parse_compiler(const XMLElement* el);
  void parse_option(const XMLElement* el, Morphology& m);
  void parse_default(const XMLElement* el, const std::string& parent);
  void parse_worldbody(const XMLElement* el, Morphology& m);
  void parse_body(const XMLElement* el, int parent, const Pose& parent_world,
                  const std::string& childclass, Morphology& m);
  Joint parse_joint(const XMLElement* el, const std::string& cls, const Pose& world);
  Geom parse_geom(const XMLElement* el, const std::string& cls, const Pose& world);
  // condim, margin, solref and solimp of a geom (a body's or the floor).
  void parse_contact(const XMLElement* el, const std::string& tag, const std::string& cls,
                     int& condim, double& margin, Vec2& solref, Vec5& solimp) const;
  void parse_inertial(const XMLElement* el, const Pose& world, Body& b);
  void parse_actuator(const XMLElement* el, Morphology& m);

  std::string source_name_;
  std::string base_dir_;
  std::vector<std::unique_ptr<XMLDocument>> docs_;
  std::map<const XMLDocument*, std::pair<std::string, std::string>> doc_info_;  // name, dir
  std::map<std::string, DefaultClass> classes_;
  bool degree_ = true;  // MuJoCo's default is degree
  bool global_ = false;
  std::string inertiafromgeom_ = "auto";
  std::map<std::string, std::pair<int, int>> joint_index_;  // name -> (body, joint)
  std::map<std::string, const XMLElement*> body_elements_;
};

const XMLDocument& Parser::load_doc(const std::string& text, const std::string& name,
                                    const std::string& dir) {
  auto doc = std::make_unique<XMLDocument>();
  if (doc->Parse(text.data(), text.size()) != tinyxml2::XML_SUCCESS) {
    // tinyxml2's text repeats the line; keep its error kind and detail only.
    std::string kind = doc->ErrorName() ? doc->ErrorName() : "XML_ERROR";
    if (kind.rfind("XML_ERROR_", 0) == 0) kind = kind.substr(10);
    for (char& c : kind) c = c == '_' ? ' ' : static_cast<char>(std::tolower(c));
    std::string detail = doc->ErrorStr() ? doc->ErrorStr() : "";
    if (const size_t p = detail.find("Line number="); p != std::string::npos) {
      const size_t colon = detail.find(": ", p);
      detail = colon == std::string::npos ? "" : detail.substr(colon + 2);
    } else {
      detail.clear();
    }
    throw Error(name + ":" + std::to_string(doc->ErrorLineNum()) + ": malformed XML: " + kind +
                (detail.empty() ? "" : " (" + detail + ")"));
  }
  if (!doc->RootElement()) throw Error(name + ":1: malformed XML: no root element");
  doc_info_[doc.get()] = {name, dir};
  docs_.push_back(std::move(doc));
  return *docs_.back();
}

std::vector<const XMLElement*> Parser::children(const XMLElement* el, int depth) {
  std::vector<const XMLElement*> out;
  for (const XMLElement* c = el->FirstChildElement(); c; c = c->NextSiblingElement()) {
    if (std::string(c->Name()) != "include") {
      out.push_back(c);
      continue;
    }
    if (depth >= kMaxIncludeDepth) fail(c, "includes nested too deeply (an include cycle?)");
    const char* file = c->Attribute("file");
    if (!file || !*file) fail(c, "missing attribute 'file'");
    const std::string& dir = doc_info_.at(c->GetDocument()).second;
    std::filesystem::path p(file);
    if (p.is_relative() && !dir.empty()) p = std::filesystem::path(dir) / p;
    std::ifstream in(p, std::ios::binary);
    if (!in) fail(c, "cannot open included file '" + p.string() + "'");
    std::ostringstream ss;
    ss << in.rdbuf();
    const XMLDocument& doc = load_doc(ss.str(), p.string(), p.parent_path().string());
    for (const XMLElement* k : children(doc.RootElement(), depth + 1)) out.push_back(k);
  }
  return out;
}

std::string Parser::where(const XMLElement* el) const {
  std::string file = source_name_;
  if (auto it = doc_info_.find(el->GetDocument()); it != doc_info_.end()) file = it->second.first;
  std::string s = file + ":" + std::to_string(el->GetLineNum()) + ": <" + el->Name();
  if (const char* n = el->Attribute("name")) s += std::string(" name=\"") + n + "\"";
  return s + ">";
}

std::vector<AttrSrc> Parser::layers(const XMLElement* el, const std::string& tag,
                                    const std::string& cls, const char* name) const {
  std::vector<AttrSrc> out;
  std::vector<const DefaultClass*> chain;
  for (std::string c = cls; !c.empty();) {
    auto it = classes_.find(c);
    if (it == classes_.end()) break;
    chain.push_back(&it->second);
    c = it->second.parent;
  }
  for (auto it = chain.rbegin(); it != chain.rend(); ++it) {
    auto t = (*it)->tags.find(tag);
    if (t == (*it)->tags.end()) continue;
    auto a = t->second.find(name);
    if (a != t->second.end()) out.push_back(a->second);
  }
  if (const char* v = el->Attribute(name)) out.push_back({v, el});
  return out;
}

std::optional<AttrSrc> Parser::attr(const XMLElement* el, const std::string& tag,
                                    const std::string& cls, const char* name) const {
  std::vector<AttrSrc> l = layers(el, tag, cls, name);
  if (l.empty()) return std::nullopt;
  return l.back();
}

std::vector<double> Parser::numbers(const AttrSrc& a, const char* name, size_t min_n,
                                    size_t max_n) const {
  std::vector<double> out;
  const std::string& s = a.value;
  size_t i = 0;
  while (true) {
    while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
    if (i >= s.size()) break;
    size_t j = i;
    while (j < s.size() && !std::isspace(static_cast<unsigned char>(s[j]))) ++j;
    const std::string tok = s.substr(i, j - i);
    const char* b = tok.data();
    if (*b == '+') ++b;
    double v = 0;
    auto [ptr, ec] = std::from_chars(b, tok.data() + tok.size(), v);
    if (ec != std::errc() || ptr != tok.data() + tok.size())
      fail(a.el, std::string(name) + "=\"" + s + "\": '" + tok + "' is not a number");
    if (!std::isfinite(v))
      fail(a.el, std::string(name) + "=\"" + s + "\": '" + tok + "' is not finite");
    out.push_back(v);
    i = j;
  }
  if (out.size() < min_n || out.size() > max_n) {
    const std::string want = min_n == max_n
                                 ? std::to_string(min_n)
                                 : std::to_string(min_n) + " to " + std::to_string(max_n);
    fail(a.el, std::string(name) + "=\"" + s + "\": expected " + want + " number(s), got " +
                   std::to_string(out.size()));
  }
  return out;
}

double Parser::scalar(const XMLElement* el, const std::string& tag, const std::string& cls,
                      const char* name, double def) const {
  auto a = attr(el, tag, cls, name);
  return a ? numbers(*a, name, 1, 1)[0] : def;
}

int Parser::integer(const XMLElement* el, const std::string& tag, const std::string& cls,
                    const char* name, int def) const {
  auto a = attr(el, tag, cls, name);
  if (!a) return def;
  const double v = numbers(*a, name, 1, 1)[0];
  if (v != std::floor(v) || std::abs(v) > 1e9)
    fail(a->el, std::string(name) + "=\"" + a->value + "\": expected an integer");
  return static_cast<int>(v);
}

std::optional<std::vector<double>> Parser::vec(const XMLElement* el, const std::string& tag,
                                               const std::string& cls, const char* name,
                                               size_t n) const {
  auto a = attr(el, tag, cls, name);
  if (!a) return std::nullopt;
  return numbers(*a, name, n, n);
}

void Parser::vec_partial(const XMLElement* el, const std::string& tag, const std::string& cls,
                         const char* name, double* dst, size_t n) const {
  // MuJoCo reads fewer values than the full size and keeps the rest (e.g. friction="0.9").
  for (const AttrSrc& a : layers(el, tag, cls, name)) {
    const std::vector<double> v = numbers(a, name, 1, n);
    for (size_t i = 0; i < v.size(); ++i) dst[i] = v[i];
  }
}

int Parser::tristate(const XMLElement* el, const std::string& tag, const std::string& cls,
                     const char* name) const {
  const std::string v = keyword(el, tag, cls, name, "auto", {"true", "false", "auto"});
  return v == "true" ? 1 : v == "false" ? 0 : -1;
}

std::string Parser::keyword(const XMLElement* el, const std::string& tag, const std::string& cls,
                            const char* name, const std::string& def,
                            const std::vector<std::string>& allowed) const {
  auto a = attr(el, tag, cls, name);
  if (!a) return def;
  for (const std::string& s : allowed)
    if (a->value == s) return s;
  std::string list;
  for (const std::string& s : allowed) list += (list.empty() ? "" : ", ") + s;
  fail(a->el, std::string(name) + "=\"" + a->value + "\": expected one of " + list);
}

std::string Parser::element_class(const XMLElement* el, const std::string& inherited) const {
  if (const char* c = el->Attribute("class")) {
    if (!classes_.count(c)) fail(el, std::string("unknown default class '") + c + "'");
    return c;
  }
  return inherited;
}

std::optional<Quat> Parser::orientation(const XMLElement* el, const std::string& tag,
                                        const std::string& cls) const {
  for (const char* unsupported : {"euler", "xyaxes", "zaxis"})
    if (el->Attribute(unsupported))
      fail(el, std::string("orientation attribute '") + unsupported +
                   "' is not supported (use quat or axisangle)");
  // The element's own attribute wins over a default of either kind.
  auto q = vec(el, tag, cls, "quat", 4);
  auto aa = vec(el, tag, cls, "axisangle", 4);
  if (el->Attribute("quat") && el->Attribute("axisangle"))
    fail(el, "both quat and axisangle given; use one");
  const bool use_aa = el->Attribute("axisangle") || (!el->Attribute("quat") && aa);
  if (use_aa) {
    const Vec3 axis{(*aa)[0], (*aa)[1], (*aa)[2]};
    if (norm(axis) < 1e-12) fail(el, "axisangle: zero axis");
    return quat_from_axis_angle(axis, (*aa)[3] * (degree_ ? kDegree : 1.0));
  }
  if (q) {
    const double n =
        std::sqrt((*q)[0] * (*q)[0] + (*q)[1] * (*q)[1] + (*q)[2] * (*q)[2] + (*q)[3] * (*q)[3]);
    if (n < 1e-12) fail(el, "quat: zero quaternion");
    // Already-unit input is kept bit for bit, so that write_mjcf -> parse_mjcf is a fixed point.
    if (std::abs(n - 1) < 1e-15) return Quat{(*q)[0], (*q)[1], (*q)[2], (*q)[3]};
    return Quat{(*q)[0] / n, (*q)[1] / n, (*q)[2] / n, (*q)[3] / n};
  }
  return std::nullopt;
}

void Parser::parse_compiler(const XMLElement* el) {
  const std::string none;
  degree_ = keyword(el, none, none, "angle", degree_ ? "degree" : "radian", {"degree", "radian"}) ==
            "degree";
  global_ = keyword(el, none, none, "coordinate", global_ ? "global" : "local",
                    {"local", "global"}) == "global";
  inertiafromgeom_ =
      keyword(el, none, none, "inertiafromgeom", inertiafromgeom_, {"true", "false", "auto"});
}

void Parser::parse_option(const XMLElement* el, Morphology& m) {
  const std::string none;
  m.option.timestep = scalar(el, none, none, "timestep", m.option.timestep);
  if (m.option.timestep <= 0) fail(el, "timestep must be positive");
  const std::string integ =
      keyword(el, none, none, "integrator",
              m.option.integrator == Integrator::RK4 ? "RK4" : "Euler", {"Euler", "RK4"});
  m.option.integrator = integ == "RK4" ? Integrator::RK4 : Integrator::Euler;
  if (auto g = vec(el, none, none, "gravity", 3)) m.option.gravity = {(*g)[0], (*g)[1], (*g)[2]};
}

void Parser::parse_default(const XMLElement* el, const std::string& parent) {
  std::string name;
  if (const char* c = el->Attribute("class")) {
    name = c;
  } else if (parent.empty()) {
    name = "main";
  } else {
    fail(el, "a nested <default> needs a 'class'");
  }
  if (parent.empty() && name != "main" && !classes_.count("main")) classes_["main"];
  DefaultClass& dc = classes_[name];
  if (!parent.empty()) {
    if (!dc.tags.empty()) fail(el, "default class '" + name + "' defined twice");
    dc.parent = parent;
  } else if (name != "main") {
    dc.parent = "main";
  }
  for (const XMLElement* c : children(el)) {
    const std::string tag = c->Name();
    if (tag == "default") {
      parse_default(c, name);
    } else if (tag == "joint" || tag == "geom" || tag == "motor") {
      for (const tinyxml2::XMLAttribute* a = c->FirstAttribute(); a; a = a->Next()) {
        if (std::string(a->Name()) == "class") continue;
        dc.tags[tag][a->Name()] = {a->Value(), c};
      }
    }
  }
}

Joint Parser::parse_joint(const XMLElement* el, const std::string& cls, const Pose& world) {
  const std::string tag = "joint";
  Joint j;
  if (const char* n = el->Attribute("name")) j.name = n;
  const std::string type = attr(el, tag, cls, "type").value_or(AttrSrc{"hinge", el}).value;
  if (type == "hinge") {
    j.type = JointType::Hinge;
  } else if (type == "slide") {
    j.type = JointType::Slide;
  } else {
    fail(attr(el, tag, cls, "type")->el,
         "unknown joint type '" + type + "' (planar models use hinge or slide)");
  }
  const double ang = (j.type == JointType::Hinge && degree_) ? kDegree : 1.0;
  if (auto p = vec(el, tag, cls, "pos", 3)) j.pos = {(*p)[0], (*p)[1], (*p)[2]};
  if (auto a = vec(el, tag, cls, "axis", 3)) j.axis = {(*a)[0], (*a)[1], (*a)[2]};
  if (norm(j.axis) < 1e-12) fail(el, "axis: zero vector");
  j.axis = scale(j.axis, 1 / norm(j.axis));
  if (global_) {
    const Quat inv = quat_conj(world.quat);
    j.pos = quat_rotate(inv, sub(j.pos, world.pos));
    j.axis = quat_rotate(inv, j.axis);
  }
  auto range = vec(el, tag, cls, "range", 2);
  if (range) {
    j.range_lo = (*range)[0] * ang;
    j.range_hi = (*range)[1] * ang;
  }
  const int limited = tristate(el, tag, cls, "limited");
  // "auto" (modern MuJoCo): limited exactly when a range is given.
  j.limited = limited == 1 || (limited == -1 && range.has_value());
  if (j.limited && !(j.range_lo < j.range_hi))
    fail(el, "range: lower limit must be below the upper limit for a limited joint");
  j.stiffness = scalar(el, tag, cls, "stiffness", 0);
  j.damping = scalar(el, tag, cls, "damping", 0);
  j.armature = scalar(el, tag, cls, "armature", 0);
  j.ref = scalar(el, tag, cls, "ref", 0) * ang;
  if (j.stiffness < 0 || j.damping < 0 || j.armature < 0)
    fail(el, "stiffness, damping and armature must be non-negative");
  vec_partial(el, tag, cls, "solreflimit", j.solreflimit.data(), 2);
  vec_partial(el, tag, cls, "solimplimit", j.solimplimit.data(), 5);
  if (auto sr = attr(el, tag, cls, "springref")) {
    if (numbers(*sr, "springref", 1, 1)[0] * ang != j.ref)
      fail(sr->el, "springref different from ref is not supported");
  }
  return j;
}

Geom Parser::parse_geom(const XMLElement* el, const std::string& cls, const Pose& world) {
  const std::string tag = "geom";
  Geom g;
  if (const char* n = el->Attribute("name")) g.name = n;
  const auto type_attr = attr(el, tag, cls, "type");
  const std::string type = type_attr ? type_attr->value : "sphere";  // MuJoCo's default
  if (type == "capsule") {
    g.type = GeomType::Capsule;
  } else if (type == "sphere") {
    g.type = GeomType::Sphere;
  } else {
    fail(type_attr->el, "unknown geom type '" + type + "' (bodies take capsule or sphere)");
  }
  std::vector<double> size;
  if (auto s = attr(el, tag, cls, "size")) size = numbers(*s, "size", 1, 3);
  if (size.empty() || size[0] <= 0) fail(el, "size: a positive radius is required");
  g.radius = size[0];
  const Quat inv = quat_conj(world.quat);
  const auto to_local = [&](const Vec3& p) {
    return global_ ? quat_rotate(inv, sub(p, world.pos)) : p;
  };
  if (auto ft = vec(el, tag, cls, "fromto", 6); ft && g.type == GeomType::Capsule) {
    const Vec3 a = to_local({(*ft)[0], (*ft)[1], (*ft)[2]});
    const Vec3 b = to_local({(*ft)[3], (*ft)[4], (*ft)[5]});
    const Vec3 d = sub(b, a);
    if (norm(d) < 1e-12) fail(el, "fromto: the two end points coincide");
    g.pos = scale(add(a, b), 0.5);
    g.quat = quat_z_to(d);
    g.half_length = norm(d) / 2;
  } else {
    if (auto p = vec(el, tag, cls, "pos", 3)) g.pos = to_local({(*p)[0], (*p)[1], (*p)[2]});
    if (auto q = orientation(el, tag, cls)) g.quat = global_ ? quat_mul(inv, *q) : *q;
    if (g.type == GeomType::Capsule) {
      if (size.size() < 2 || size[1] <= 0)
        fail(el, "size: a capsule without fromto needs a positive half-length (size=\"r h\")");
      g.half_length = size[1];
    }
  }
  g.density = scalar(el, tag, cls, "density", 1000);
  if (auto mass = attr(el, tag, cls, "mass")) {
    const double mv = numbers(*mass, "mass", 1, 1)[0];
    if (mv <= 0) fail(mass->el, "mass must be positive");
    g.density = mv / geom_volume(g);
  }
  if (g.density <= 0) fail(el, "density must be positive");
  vec_partial(el, tag, cls, "friction", g.friction.data(), 3);
  g.contype = integer(el, tag, cls, "contype", 1);
  g.conaffinity = integer(el, tag, cls, "conaffinity", 1);
  parse_contact(el, tag, cls, g.condim, g.margin, g.solref, g.solimp);
  return g;
}

void Parser::parse_contact(const XMLElement* el, const std::string& tag, const std::string& cls,
                           int& condim, double& margin, Vec2& solref, Vec5& solimp) const {
  condim = integer(el, tag, cls, "condim", 3);
  if (condim != 1 && condim != 3 && condim != 4 && condim != 6)
    fail(attr(el, tag, cls, "condim")->el,
         "condim=\"" + std::to_string(condim) + "\": expected 1, 3, 4 or 6");
  margin = scalar(el, tag, cls, "margin", 0);
  if (margin < 0) fail(el, "margin must be non-negative");
  vec_partial(el, tag, cls, "solref", solref.data(), 2);
  vec_partial(el, tag, cls, "solimp", solimp.data(), 5);
}

void Parser::parse_inertial(const XMLElement* el, const Pose& world, Body& b) {
  const std::string none;
  auto mass = vec(el, none, none, "mass", 1);
  auto pos = vec(el, none, none, "pos", 3);
  if (!mass || (*mass)[0] <= 0) fail(el, "mass: a positive value is required");
  if (!pos) fail(el, "pos is required");
  b.mass = (*mass)[0];
  Vec3 p{(*pos)[0], (*pos)[1], (*pos)[2]};
  Quat q = orientation(el, none, none).value_or(Quat{1, 0, 0, 0});
  if (global_) {
    p = quat_rotate(quat_conj(world.quat), sub(p, world.pos));
    q = quat_mul(quat_conj(world.quat), q);
  }
  b.com = p;
  Mat3 local{};
  if (auto d = vec(el, none, none, "diaginertia", 3)) {
    local = {(*d)[0], 0, 0, 0, (*d)[1], 0, 0, 0, (*d)[2]};
  } else if (auto f = vec(el, none, none, "fullinertia", 6)) {
    const auto& v = *f;  // MuJoCo order: xx yy zz xy xz yz
    local = {v[0], v[3], v[4], v[3], v[1], v[5], v[4], v[5], v[2]};
  } else {
    fail(el, "diaginertia or fullinertia is required");
  }
  const Mat3 R = quat_to_mat(q);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      double s = 0;
      for (int k = 0; k < 3; ++k)
        for (int l = 0; l < 3; ++l) s += R[i * 3 + k] * local[k * 3 + l] * R[j * 3 + l];
      b.inertia[i * 3 + j] = s;
    }
}

void Parser::parse_body(const XMLElement* el, int parent, const Pose& parent_world,
                        const std::string& childclass, Morphology& m) {
  const char* name = el->Attribute("name");
  if (!name || !*name) fail(el, "a body needs a name");
  if (body_elements_.count(name)) fail(el, std::string("duplicate body name '") + name + "'");
  body_elements_[name] = el;
  const std::string none;
  Body b;
  b.name = name;
  b.parent = parent;
  Vec3 pos{0, 0, 0};
  if (auto p = vec(el, none, none, "pos", 3)) pos = {(*p)[0], (*p)[1], (*p)[2]};
  Quat quat = orientation(el, none, none).value_or(Quat{1, 0, 0, 0});
  Pose world;
  if (global_) {
    world = {pos, quat};
    const Quat inv = quat_conj(parent_world.quat);
    b.pos = quat_rotate(inv, sub(pos, parent_world.pos));
    b.quat = quat_mul(inv, quat);
  } else {
    b.pos = pos;
    b.quat = quat;
    world.pos = add(parent_world.pos, quat_rotate(parent_world.quat, pos));
    world.quat = quat_mul(parent_world.quat, quat);
  }
  std::string cc = childclass;
  if (const char* c = el->Attribute("childclass")) {
    if (!classes_.count(c)) fail(el, std::string("unknown default class '") + c + "'");
    cc = c;
  }
  const int index = static_cast<int>(m.bodies.size());
  b.template_index = index;
  std::vector<const XMLElement*> kids;
  const XMLElement* inertial = nullptr;
  for (const XMLElement* c : children(el)) {
    const std::string tag = c->Name();
    if (tag == "joint") {
      Joint j = parse_joint(c, element_class(c, cc), world);
      if (!j.name.empty()) {
        if (joint_index_.count(j.name)) fail(c, "duplicate joint name '" + j.name + "'");
        joint_index_[j.name] = {index, static_cast<int>(b.joints.size())};
      }
      b.joints.push_back(j);
      if (parent >= 0 && b.joints.size() > 1)
        fail(c, "body '" + b.name +
                    "' has more than one joint (planar models give each non-root body exactly "
                    "one hinge)");
      if (parent >= 0 && j.type != JointType::Hinge)
        fail(c, "a non-root body's joint must be a hinge");
    } else if (tag == "geom") {
      b.geoms.push_back(parse_geom(c, element_class(c, cc), world));
    } else if (tag == "body") {
      kids.push_back(c);
    } else if (tag == "inertial") {
      inertial = c;
    } else if (tag == "freejoint") {
      fail(c, "free joints are not supported (the root carries slide x, slide z, hinge y)");
    }
  }
  if (parent < 0) {
    const bool ok = b.joints.size() == 3 && b.joints[0].type == JointType::Slide &&
                    b.joints[1].type == JointType::Slide && b.joints[2].type == JointType::Hinge &&
                    std::abs(std::abs(quat_rotate(world.quat, b.joints[0].axis)[0]) - 1) < 1e-6 &&
                    std::abs(std::abs(quat_rotate(world.quat, b.joints[1].axis)[2]) - 1) < 1e-6 &&
                    std::abs(std::abs(quat_rotate(world.quat, b.joints[2].axis)[1]) - 1) < 1e-6;
    if (!ok)
      fail(el,
           "the root body must carry exactly three joints, in order: slide along x, slide "
           "along z, hinge about y");
  } else if (b.joints.empty()) {
    fail(el, "body '" + b.name + "' has no joint (each non-root body needs exactly one hinge)");
  }
  const bool from_inertial =
      inertiafromgeom_ == "false" || (inertiafromgeom_ == "auto" && inertial != nullptr);
  if (from_inertial) {
    if (!inertial) fail(el, "inertiafromgeom=\"false\" but the body has no <inertial>");
    for (Geom& g : b.geoms) g.mass = g.density * geom_volume(g);
    parse_inertial(inertial, world, b);
  } else {
    compute_inertia_from_geoms(b);
  }
  if (!(b.mass > 0)) fail(el, "body '" + b.name + "' has no mass (it needs at least one geom)");
  m.bodies.push_back(std::move(b));
  for (const XMLElement* k : kids) parse_body(k, index, world, cc, m);
}

void Parser::parse_worldbody(const XMLElement* el, Morphology& m) {
  bool have_floor = false;
  bool have_body = false;
  for (const XMLElement* c : children(el)) {
    const std::string tag = c->Name();
    if (tag == "geom") {
      const std::string cls = element_class(c, "main");
      const auto type = attr(c, "geom", cls, "type");
      if (!type || type->value != "plane")
        fail(c, "only a plane (the floor) may sit in the worldbody; put other geoms in a body");
      if (have_floor) fail(c, "a second floor plane");
      have_floor = true;
      vec_partial(c, "geom", cls, "friction", m.floor.friction.data(), 3);
      m.floor.contype = integer(c, "geom", cls, "contype", 1);
      m.floor.conaffinity = integer(c, "geom", cls, "conaffinity", 1);
      parse_contact(c, "geom", cls, m.floor.condim, m.floor.margin, m.floor.solref, m.floor.solimp);
    } else if (tag == "body") {
      if (have_body) fail(c, "a second root body (the model must be one tree rooted at the torso)");
      have_body = true;
      parse_body(c, -1, Pose{}, "main", m);
    }
  }
  if (!have_body) fail(el, "empty worldbody: no body");
}

void Parser::parse_actuator(const XMLElement* el, Morphology& m) {
  for (const XMLElement* c : children(el)) {
    const std::string tag = c->Name();
    if (tag != "motor") fail(c, "unsupported actuator <" + tag + "> (only <motor> is supported)");
    const std::string cls = element_class(c, "main");
    Motor mo;
    if (const char* n = c->Attribute("name")) mo.name = n;
    const auto joint = attr(c, tag, cls, "joint");
    if (!joint || joint->value.empty()) fail(c, "missing attribute 'joint'");
    mo.joint = joint->value;
    auto it = joint_index_.find(mo.joint);
    if (it == joint_index_.end()) fail(c, "motor names a missing joint '" + mo.joint + "'");
    Body& b = m.bodies[static_cast<size_t>(it->second.first)];
    if (b.parent < 0) fail(c, "joint '" + mo.joint + "' belongs to the root and cannot be driven");
    if (b.motor >= 0) fail(c, "body '" + b.name + "' already has a motor");
    if (auto g = attr(c, tag, cls, "gear")) mo.gear = numbers(*g, "gear", 1, 6)[0];
    if (auto r = vec(c, tag, cls, "ctrlrange", 2)) {
      mo.ctrl_lo = (*r)[0];
      mo.ctrl_hi = (*r)[1];
      const int lim = tristate(c, tag, cls, "ctrllimited");
      mo.ctrllimited = lim != 0;
    } else {
      mo.ctrllimited = tristate(c, tag, cls, "ctrllimited") == 1;
    }
    if (mo.ctrllimited && !(mo.ctrl_lo < mo.ctrl_hi))
      fail(c, "ctrlrange: lower limit must be below the upper limit");
    mo.template_index = static_cast<int>(m.motors.size());
    b.motor = static_cast<int>(m.motors.size());
    m.motors.push_back(mo);
  }
}

Morphology Parser::parse(const std::string& text) {
  const XMLDocument& doc = load_doc(text, source_name_, base_dir_);
  const XMLElement* root = doc.RootElement();
  if (std::string(root->Name()) != "mujoco") fail(root, "the root element must be <mujoco>");
  Morphology m;
  m.family = "custom";
  m.source = source_name_;
  if (const char* model = root->Attribute("model")) m.name = model;
  if (m.name.empty()) m.name = std::filesystem::path(source_name_).stem().string();
  // MuJoCo reads the sections in a fixed order whatever the file order (walker lists its
  // actuators before the worldbody), so sort the top-level elements first.
  const std::vector<const XMLElement*> top = children(root);
  const auto each = [&](const char* tag, auto&& fn) {
    for (const XMLElement* c : top)
      if (std::string(c->Name()) == tag) fn(c);
  };
  each("compiler", [&](const XMLElement* c) { parse_compiler(c); });
  each("option", [&](const XMLElement* c) { parse_option(c, m); });
  each("default", [&](const XMLElement* c) { parse_default(c, ""); });
  if (!classes_.count("main")) classes_["main"];
  int worldbodies = 0;
  each("worldbody", [&](const XMLElement* c) {
    if (worldbodies++) fail(c, "a second <worldbody>");
    parse_worldbody(c, m);
  });
  if (!worldbodies) fail(root, "no <worldbody>");
  each("actuator", [&](const XMLElement* c) { parse_actuator(c, m); });
  each("custom", [&](const XMLElement* c) {
    for (const XMLElement* t : children(c)) {
      const char* name = t->Attribute("name");
      if (std::string(t->Name()) != "text" || !name || std::string(name) != kBaseText) continue;
      const char* data = t->Attribute("data");
      if (!data || !*data) fail(t, std::string("<text name=\"") + kBaseText + "\"> without data");
      m.base = data;
    }
  });
  return m;
}

// Shortest text that reads back to the same double.
std::string num(double v) {
  char buf[64];
  for (int prec = 15; prec <= 17; ++prec) {
    std::snprintf(buf, sizeof buf, "%.*g", prec, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  return buf;
}

template <size_t N>
std::string nums(const std::array<double, N>& v) {
  std::string s;
  for (size_t i = 0; i < N; ++i) {
    if (i) s += ' ';
    s += num(v[i]);
  }
  return s;
}

std::string xml_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

// Closes the attribute before it and writes condim, margin, solref and solimp.
std::string contact_attrs(int condim, double margin, const Vec2& solref, const Vec5& solimp) {
  return "\" condim=\"" + std::to_string(condim) + "\" margin=\"" + num(margin) + "\" solref=\"" +
         nums(solref) + "\" solimp=\"" + nums(solimp) + "\"";
}

void write_body(std::ostringstream& o, const Morphology& m, int bi, int depth) {
  const Body& b = m.bodies[static_cast<size_t>(bi)];
  const std::string ind(static_cast<size_t>(2 * depth), ' ');
  o << ind << "<body name=\"" << xml_escape(b.name) << "\" pos=\"" << nums(b.pos) << "\" quat=\""
    << nums(b.quat) << "\">\n";
  for (const Joint& j : b.joints) {
    o << ind << "  <joint";
    if (!j.name.empty()) o << " name=\"" << xml_escape(j.name) << "\"";
    o << " type=\"" << (j.type == JointType::Hinge ? "hinge" : "slide") << "\" pos=\""
      << nums(j.pos) << "\" axis=\"" << nums(j.axis) << "\" limited=\""
      << (j.limited ? "true" : "false") << "\" range=\"" << num(j.range_lo) << " "
      << num(j.range_hi) << "\" stiffness=\"" << num(j.stiffness) << "\" damping=\""
      << num(j.damping) << "\" armature=\"" << num(j.armature) << "\" ref=\"" << num(j.ref)
      << "\" solreflimit=\"" << nums(j.solreflimit) << "\" solimplimit=\"" << nums(j.solimplimit)
      << "\"/>\n";
  }
  for (const Geom& g : b.geoms) {
    o << ind << "  <geom";
    if (!g.name.empty()) o << " name=\"" << xml_escape(g.name) << "\"";
    o << " type=\"" << (g.type == GeomType::Capsule ? "capsule" : "sphere") << "\" pos=\""
      << nums(g.pos) << "\" quat=\"" << nums(g.quat) << "\" size=\"" << num(g.radius);
    if (g.type == GeomType::Capsule) o << " " << num(g.half_length);
    o << "\" density=\"" << num(g.density) << "\" friction=\"" << nums(g.friction)
      << "\" contype=\"" << g.contype << "\" conaffinity=\"" << g.conaffinity
      << contact_attrs(g.condim, g.margin, g.solref, g.solimp) << "/>\n";
  }
  for (size_t c = 0; c < m.bodies.size(); ++c)
    if (m.bodies[c].parent == bi) write_body(o, m, static_cast<int>(c), depth + 1);
  o << ind << "</body>\n";
}

}  // namespace

Morphology read_mjcf(const std::string& xml_text, const std::string& source_name,
                     const std::string& base_dir) {
  return Parser(source_name, base_dir).parse(xml_text);
}

Morphology read_mjcf_file(const std::string& path) {
  return read_mjcf(read_file(path), path, std::filesystem::path(path).parent_path().string());
}

std::string write_mjcf(const Morphology& m) {
  std::ostringstream o;
  o << "<mujoco model=\"" << xml_escape(m.name) << "\">\n";
  o << "  <compiler angle=\"radian\" coordinate=\"local\" inertiafromgeom=\"true\"/>\n";
  o << "  <option timestep=\"" << num(m.option.timestep) << "\" integrator=\""
    << (m.option.integrator == Integrator::RK4 ? "RK4" : "Euler") << "\" gravity=\""
    << nums(m.option.gravity) << "\"/>\n";
  o << "  <worldbody>\n";
  o << "    <geom name=\"floor\" type=\"plane\" pos=\"0 0 0\" size=\"40 40 40\" friction=\""
    << nums(m.floor.friction) << "\" contype=\"" << m.floor.contype << "\" conaffinity=\""
    << m.floor.conaffinity
    << contact_attrs(m.floor.condim, m.floor.margin, m.floor.solref, m.floor.solimp) << "/>\n";
  for (size_t i = 0; i < m.bodies.size(); ++i)
    if (m.bodies[i].parent < 0) write_body(o, m, static_cast<int>(i), 2);
  o << "  </worldbody>\n";
  o << "  <actuator>\n";
  for (const Motor& mo : m.motors) {
    o << "    <motor";
    if (!mo.name.empty()) o << " name=\"" << xml_escape(mo.name) << "\"";
    o << " joint=\"" << xml_escape(mo.joint) << "\" gear=\"" << num(mo.gear) << "\" ctrllimited=\""
      << (mo.ctrllimited ? "true" : "false") << "\" ctrlrange=\"" << num(mo.ctrl_lo) << " "
      << num(mo.ctrl_hi) << "\"/>\n";
  }
  o << "  </actuator>\n";
  if (!m.base.empty())
    o << "  <custom>\n    <text name=\"" << kBaseText << "\" data=\"" << xml_escape(m.base)
      << "\"/>\n  </custom>\n";
  o << "</mujoco>\n";
  return o.str();
}

}  // namespace anymorph::morph
