// The attention picture (docs/method.md, Attention picture): over one deterministic episode,
// the maximum over time of each cell of the last decoder layer's head-averaged cross-attention,
// motors x sensors, with the names of both.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "morphologies/morphology.h"
#include "policy/models/anymorph.h"
#include "policy/models/network.h"
#include "sim/model.h"
#include "sim/observation.h"
#include "sim/physics.h"

namespace anymorph::rl {

// "<body>:<value>" for the 19 values of each body (docs/benchmark.md, Observations), bodies in
// pre-order: x y z vx vy vz wx wy wz rx ry rz limb0..limb3, then angle lo hi (benchmark layout)
// or angle velocity zero (restricted).
std::vector<std::string> sensor_names(const sim::Model& m,
                                      sim::Observation layout = sim::Observation::benchmark);
// The motors' names in action order.
std::vector<std::string> motor_names(const sim::Model& m);

struct AttentionMap {
  std::string morph;
  int n_a = 0, n_s = 0;
  std::vector<double> max;   // [N_A, N_S] maximum over the episode's steps
  std::vector<double> mean;  // [N_A, N_S] mean over the steps
  std::vector<std::string> motors, sensors;
  double ret = 0;
  int length = 0;
};

// The actor must have cross-attention (AnyMorph); the episode uses its observation layout.
AttentionMap attention_map(const policy::Network<float>& actor, const morph::Morphology& m,
                           sim::Physics physics, uint64_t seed, int max_episode_steps);
AttentionMap attention_map(const policy::Model<float>& actor, const morph::Morphology& m,
                           sim::Physics physics, uint64_t seed, int max_episode_steps);

// One row per motor: motor, then one column per sensor (the maximum).
std::string attention_csv(const AttentionMap& a);

}  // namespace anymorph::rl
