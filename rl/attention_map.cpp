#include "rl/attention_map.h"

#include <cstdio>

#include "policy/models/families.h"
#include "rl/episode.h"
#include "sim/model.h"

namespace anymorph::rl {

std::vector<std::string> sensor_names(const sim::Model& m, sim::Observation layout) {
  static constexpr const char* kValue[19] = {
      "x",  "y",  "z",     "vx",    "vy",    "vz",    "wx",    "wy", "wz", "rx",
      "ry", "rz", "limb0", "limb1", "limb2", "limb3", "angle", "lo", "hi"};
  std::vector<std::string> out;
  for (const std::string& b : m.body_name)
    for (int i = 0; i < 19; ++i) {
      const char* v = kValue[i];
      if (layout == sim::Observation::restricted && i == 17) v = "velocity";
      if (layout == sim::Observation::restricted && i == 18) v = "zero";
      std::string n = b;  // append, not operator+: GCC 12 -O3 warns falsely (-Wrestrict) on that
      n.append(":").append(v);
      out.push_back(std::move(n));
    }
  return out;
}

std::vector<std::string> motor_names(const sim::Model& m) {
  return m.motor_name;
}

AttentionMap attention_map(const policy::Model<float>& actor, const morph::Morphology& m,
                           sim::Physics physics, uint64_t seed, int max_episode_steps) {
  return attention_map(policy::AnyMorphNetwork<float>(actor), m, physics, seed, max_episode_steps);
}

AttentionMap attention_map(const policy::Network<float>& actor, const morph::Morphology& m,
                           sim::Physics physics, uint64_t seed, int max_episode_steps) {
  EpisodeOptions eo;
  eo.seed = seed;
  eo.max_steps = max_episode_steps;
  eo.physics = physics;
  eo.attention = true;
  EpisodeTrace tr = run_episode(actor, m, eo);
  const sim::Model model = sim::compile_model(m);
  AttentionMap a;
  a.morph = tr.morph;
  a.n_a = tr.n_a, a.n_s = tr.n_s;
  a.max = std::move(tr.attn_max);
  a.mean = std::move(tr.attn_mean);
  a.sensors = sensor_names(model, sim::parse_observation(actor.observation()));
  a.motors = motor_names(model);
  a.ret = tr.ret;
  a.length = tr.length;
  return a;
}

std::string attention_csv(const AttentionMap& a) {
  std::string out = "motor";
  for (const auto& s : a.sensors) out += "," + s;
  out += "\n";
  char buf[32];
  for (int i = 0; i < a.n_a; ++i) {
    out += a.motors[i];
    for (int s = 0; s < a.n_s; ++s) {
      std::snprintf(buf, sizeof buf, ",%.6g", a.max[std::size_t(i) * a.n_s + s]);
      out += buf;
    }
    out += "\n";
  }
  return out;
}

}  // namespace anymorph::rl
