// One deterministic episode of an actor on one body, with what the experiments need recorded:
// sensor corruption (readings replaced by N(0,1) noise), the last decoder layer's cross-attention
// (mean and per-cell maximum over time), and body poses for pictures.
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "morphologies/morphology.h"
#include "policy/models/anymorph.h"
#include "policy/models/network.h"
#include "sim/world.h"

namespace anymorph::rl {

struct EpisodeOptions {
  uint64_t seed = 0;  // environment reset seed
  sim::Physics physics = sim::Physics::bullet;
  int max_steps = 1000;       // time limit
  std::vector<char> corrupt;  // [N_S] 1: the policy sees N(0,1) noise instead; empty: none
  uint64_t noise_seed = 0;    // stream of the corruption noise
  bool attention = false;     // accumulate attn_mean / attn_max (AnyMorph only: an error for a
                              // network without cross-attention)
  int frame_every = 0;        // > 0: record the body poses at step 0 and every k steps
  // Called with each step's head-averaged cross-attention [N_A, N_S] (tests check it).
  std::function<void(int step, std::span<const float> attn)> on_attention;
};

struct EpisodeTrace {
  std::string morph;
  double ret = 0;  // undiscounted return
  int length = 0;
  std::string end_reason;  // the environment's reason, or "time limit"
  int n_a = 0, n_s = 0;
  std::vector<double> attn_mean;                         // [N_A, N_S] mean over the steps
  std::vector<double> attn_max;                          // [N_A, N_S] maximum over the steps
  std::vector<std::vector<sim::BodyKinematics>> frames;  // [frames][nbody]
  std::vector<int> frame_steps;                          // [frames] step of each frame
  double dt = 0;                                         // seconds per environment step
};

// Actions are the actor's deterministic output for the (possibly corrupted) observation; the
// environment, the reset noise and the corruption noise all come from the seeds, so the same
// options give the same trace.
EpisodeTrace run_episode(const policy::Network<float>& actor, const morph::Morphology& m,
                         const EpisodeOptions& opt);
// An AnyMorph model (runs a copy behind the Network interface).
EpisodeTrace run_episode(const policy::Model<float>& actor, const morph::Morphology& m,
                         const EpisodeOptions& opt);

}  // namespace anymorph::rl
