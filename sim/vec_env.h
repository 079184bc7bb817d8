// Many environments (any mix of morphologies) stepped together on a thread pool. Each env owns
// its physics world and its seeds follow from (seed, env index, episode number), so results
// depend on the seed only, not on the thread count or on which thread ran which env.
#pragma once

#include <cstdint>
#include <vector>

#include "morphologies/morphology.h"
#include "sim/env.h"

namespace anymorph::sim {

class VecEnv {
 public:
  // threads >= 1: worker threads used by step() and reset().
  VecEnv(const std::vector<morph::Morphology>& morphs, int threads, uint64_t seed,
         EnvOptions options = {});

  int size() const { return static_cast<int>(envs_.size()); }
  int threads() const { return threads_; }
  Env& env(int i) { return envs_.at(i); }
  const Env& env(int i) const { return envs_.at(i); }
  // Current observation of env i (the new episode's first one after an automatic reset).
  const std::vector<double>& obs(int i) const { return envs_.at(i).observation(); }
  // Episodes env i has started.
  uint64_t episodes(int i) const { return episodes_.at(i); }

  // Starts a new episode in every env.
  void reset();
  // actions: (size) vectors, actions[i] of env i's act_size. results: resized to size(); each
  // holds that env's step (obs = the state the action led to). An env whose episode ended is
  // reset at once, so obs(i) is ready for the next action.
  void step(const std::vector<std::vector<double>>& actions, std::vector<StepResult>& results);

  // The seed of env i's episode k.
  uint64_t episode_seed(int i, uint64_t k) const;

 private:
  std::vector<Env> envs_;
  std::vector<uint64_t> episodes_;
  int threads_;
  uint64_t seed_;
};

}  // namespace anymorph::sim
