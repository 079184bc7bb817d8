#include "sim/vec_env.h"

#include <exception>
#include <stdexcept>
#include <string>

#include "core/rng.h"

namespace anymorph::sim {
namespace {

using core::splitmix64;

// Runs f(i) for i in [0, n) on `threads` threads; rethrows the exception of the lowest i.
template <class F>
void parallel_for(int n, int threads, F&& f) {
  std::vector<std::exception_ptr> errors(n);
#pragma omp parallel for schedule(static) num_threads(threads)
  for (int i = 0; i < n; ++i) {
    try {
      f(i);
    } catch (...) {
      errors[i] = std::current_exception();
    }
  }
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace

VecEnv::VecEnv(const std::vector<morph::Morphology>& morphs, int threads, uint64_t seed,
               EnvOptions options)
    : threads_(threads), seed_(seed) {
  if (threads < 1)
    throw std::invalid_argument("VecEnv: threads must be >= 1, got " + std::to_string(threads));
  if (morphs.empty()) throw std::invalid_argument("VecEnv: no morphologies");
  envs_.reserve(morphs.size());
  for (const auto& m : morphs) envs_.emplace_back(m, options);
  episodes_.assign(morphs.size(), 0);
  reset();
}

uint64_t VecEnv::episode_seed(int i, uint64_t k) const {
  return splitmix64(splitmix64(seed_ ^ splitmix64(static_cast<uint64_t>(i))) + k);
}

void VecEnv::start(int i, uint64_t seed) {
  envs_.at(i).reset(seed);
}

void VecEnv::step_some(std::span<const int> which, const std::vector<std::vector<double>>& actions,
                       std::vector<StepResult>& results) {
  if (actions.size() != envs_.size() || results.size() != envs_.size())
    throw std::invalid_argument(
        "VecEnv::step_some: actions and results must have one entry per "
        "environment (" +
        std::to_string(envs_.size()) + ")");
  parallel_for(static_cast<int>(which.size()), threads_, [&](int n) {
    const int i = which[n];
    envs_.at(i).step(actions[i], results[i]);
  });
}

void VecEnv::observation_f32(int i, std::span<float> out) const {
  const std::vector<double>& o = envs_.at(i).observation();
  if (out.size() != o.size())
    throw std::invalid_argument("VecEnv::observation_f32: " + std::to_string(out.size()) +
                                " values for the " + std::to_string(o.size()) +
                                " observations of '" + envs_[i].name() + "'");
  for (std::size_t s = 0; s < o.size(); ++s) out[s] = static_cast<float>(o[s]);
}

void VecEnv::reset() {
  parallel_for(size(), threads_, [&](int i) { envs_[i].reset(episode_seed(i, episodes_[i]++)); });
}

void VecEnv::step(const std::vector<std::vector<double>>& actions,
                  std::vector<StepResult>& results) {
  if (actions.size() != envs_.size())
    throw std::invalid_argument("VecEnv::step: " + std::to_string(actions.size()) +
                                " actions for " + std::to_string(envs_.size()) + " environments");
  results.resize(envs_.size());
  parallel_for(size(), threads_, [&](int i) {
    Env& e = envs_[i];
    e.step(actions[i], results[i]);
    if (results[i].terminated || results[i].truncated) e.reset(episode_seed(i, episodes_[i]++));
  });
}

}  // namespace anymorph::sim
