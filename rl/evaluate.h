// Evaluation: deterministic episodes of a policy on given morphologies, batched over the episodes
// of one body, with per-morphology means and 95% confidence intervals.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "morphologies/morphology.h"
#include "policy/models/anymorph.h"
#include "policy/models/network.h"
#include "rl/stats.h"
#include "sim/physics.h"

namespace anymorph::rl {

// Every evaluation runs the benchmark's full episodes, whatever time limit training used, so that
// returns compare across runs and with published numbers.
inline constexpr int kBenchmarkEpisodeSteps = 1000;

struct EvalOptions {
  std::string policy = "actor";  // "actor" (deterministic, no noise), "random" or "zero"
  int episodes = 10;             // per morphology
  uint64_t seed = 1'000'003;     // episode seeds: distinct from any training seed stream
  int threads = 2;
  int max_episode_steps = kBenchmarkEpisodeSteps;
  sim::Physics physics = sim::Physics::bullet;
};

struct MorphEval {
  std::string name;
  std::vector<double> returns;  // per episode
  std::vector<int> lengths;
  std::vector<std::string> reasons;  // why each episode ended ("time limit" at the limit)
  MeanCI ret;
};

struct EvalResult {
  std::string split;
  std::string policy;
  std::string physics;  // the engine the episodes ran on
  std::vector<MorphEval> morphs;
  MeanCI overall;   // mean over morphologies of their mean return; CI over those means
  MeanCI episodes;  // every episode of every morphology pooled; CI over those episodes
};

// `actor` may be null for the random and zero policies.
EvalResult evaluate(const policy::Network<float>* actor,
                    const std::vector<morph::Morphology>& morphs, const EvalOptions& opt);
// An AnyMorph model (evaluated through a copy behind the Network interface).
EvalResult evaluate(const policy::Model<float>* actor, const std::vector<morph::Morphology>& morphs,
                    const EvalOptions& opt);

std::string eval_table(const EvalResult& r);
// Several policies on the same bodies, one column each (mean +- 95% CI over episodes), and a
// last row with every episode pooled.
std::string side_by_side_table(const std::vector<EvalResult>& rs);
std::string eval_json(const EvalResult& r);

}  // namespace anymorph::rl
