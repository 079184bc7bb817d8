// Small helpers shared by the sim tests.
#pragma once

#include <cmath>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "morphologies/library.h"
#include "sim/env.h"

namespace anymorph::sim::test {

inline int body_index(const Model& m, const std::string& name) {
  for (int b = 0; b < m.nbody; ++b)
    if (m.body_name[b] == name) return b;
  throw std::runtime_error("no body " + name);
}

inline bool all_finite(const std::vector<double>& v) {
  for (double x : v)
    if (!std::isfinite(x)) return false;
  return true;
}

// Uniform actions in [-1, 1] from a fixed generator.
struct RandomPolicy {
  std::mt19937_64 rng;
  explicit RandomPolicy(uint64_t seed) : rng(seed) {}
  void operator()(std::vector<double>& a) {
    for (double& x : a) x = 2 * (static_cast<double>(rng() >> 11) * 0x1.0p-53) - 1;
  }
};

// The model pose at rest, lifted by `dz` metres.
inline void set_pose(Env& env, double dz = 0, std::vector<double> qdot = {}) {
  std::vector<double> q = env.model().qpos0;
  q[1] += dz;
  if (qdot.empty()) qdot.assign(q.size(), 0);
  env.set_state(q, qdot);
}

}  // namespace anymorph::sim::test
