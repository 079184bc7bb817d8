#include "morphologies/tokens.h"

#include "morphologies/error.h"
#include "morphologies/library.h"

namespace anymorph::morph {
namespace {

// Offsets follow the family order; each real family spans its template's bodies / motors.
struct Offsets {
  int obs = 0;
  int act = 0;
};

Offsets offsets_of(const std::string& family) {
  Offsets o;
  for (const std::string& f : family_names()) {
    if (f == family) return o;
    if (f == "custom") break;
    const Morphology& t = family_template(f);
    o.obs += kObsPerBody * static_cast<int>(t.bodies.size());
    o.act += static_cast<int>(t.motors.size());
  }
  throw Error("unknown family '" + family +
              "' (families: cheetah, walker, humanoid, hopper, custom)");
}

void check_custom_size(const Morphology& m) {
  if (m.family == "custom" && static_cast<int>(m.bodies.size()) > kMaxCustomBodies)
    throw Error(m.name + ": a custom robot may have at most " + std::to_string(kMaxCustomBodies) +
                " bodies for tokens (it has " + std::to_string(m.bodies.size()) + ")");
}

}  // namespace

std::vector<int> observation_tokens(const Morphology& m) {
  check_custom_size(m);
  const int off = offsets_of(m.family).obs;
  std::vector<int> out;
  out.reserve(m.bodies.size() * kObsPerBody);
  for (const Body& b : m.bodies)
    for (int i = 0; i < kObsPerBody; ++i) out.push_back(off + kObsPerBody * b.template_index + i);
  return out;
}

std::vector<int> action_tokens(const Morphology& m) {
  check_custom_size(m);
  const int off = offsets_of(m.family).act;
  std::vector<int> out;
  out.reserve(m.motors.size());
  for (const Motor& mo : m.motors) out.push_back(off + mo.template_index);
  return out;
}

int obs_token_offset(const std::string& family) {
  return offsets_of(family).obs;
}
int act_token_offset(const std::string& family) {
  return offsets_of(family).act;
}
int obs_vocab_size() {
  return offsets_of("custom").obs + kObsPerBody * kMaxCustomBodies;
}
int act_vocab_size() {
  return offsets_of("custom").act + kMaxCustomBodies - 1;
}
int observation_size(const Morphology& m) {
  return kObsPerBody * static_cast<int>(m.bodies.size());
}
int action_size(const Morphology& m) {
  return static_cast<int>(m.motors.size());
}

}  // namespace anymorph::morph
