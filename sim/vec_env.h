// Many environments (any mix of morphologies) stepped together on a thread pool: the one rollout
// path of training, evaluation and the experiments. Two ways to drive it:
// - Gymnasium's vector env: reset() and step() start every episode themselves, seeded from
//   (seed, env index, episode number), and reset an env as soon as its episode ends;
// - caller-run episodes (training rounds, evaluation): start(i, seed) begins env i's episode from
//   the caller's seed, step_some() steps the listed envs once, and nothing resets on its own.
// Either way an env's numbers depend on the seeds only, not on the thread count.
#pragma once

#include <cstdint>
#include <span>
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

  // Begins env i's episode from `seed`.
  void start(int i, uint64_t seed);
  // Steps each env in `which` once (in parallel) with actions[i]; results[i] gets its step.
  // actions and results are indexed by env and sized size(); entries of envs not in `which` are
  // left alone. An env whose episode ended stays ended until start().
  void step_some(std::span<const int> which, const std::vector<std::vector<double>>& actions,
                 std::vector<StepResult>& results);
  // Env i's current observation as the networks take it (float), into out (its obs_size()).
  void observation_f32(int i, std::span<float> out) const;

 private:
  std::vector<Env> envs_;
  std::vector<uint64_t> episodes_;
  int threads_;
  uint64_t seed_;
};

}  // namespace anymorph::sim
