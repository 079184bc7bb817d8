#include "rl/episode.h"

#include <algorithm>
#include <stdexcept>

#include "core/rng.h"
#include "policy/models/families.h"
#include "rl/run_io.h"
#include "sim/env.h"
#include "sim/vec_env.h"

namespace anymorph::rl {

EpisodeTrace run_episode(const policy::Model<float>& actor, const morph::Morphology& m,
                         const EpisodeOptions& opt) {
  return run_episode(policy::AnyMorphNetwork<float>(actor), m, opt);
}

EpisodeTrace run_episode(const policy::Network<float>& actor, const morph::Morphology& m,
                         const EpisodeOptions& opt) {
  if (opt.max_steps < 1) throw std::invalid_argument("episode time limit must be at least 1 step");
  // The episode is seeded here (start below), so the runner's own seed goes unused.
  sim::VecEnv envs({m}, 1, 0,
                   sim::EnvOptions{opt.physics, sim::parse_observation(actor.observation())});
  const sim::Env& env = envs.env(0);
  const MorphSpec spec = spec_of(env, m);
  const int S = spec.obs_dim(), A = spec.act_dim();
  if (!opt.corrupt.empty() && int(opt.corrupt.size()) != S)
    throw std::invalid_argument("corruption mask has " + std::to_string(opt.corrupt.size()) +
                                " entries for the " + std::to_string(S) + " sensors of " + m.name);
  EpisodeTrace tr;
  tr.morph = env.name();
  tr.n_a = A, tr.n_s = S;
  tr.dt = env.model().rules.dt();
  const bool want_attn = opt.attention || bool(opt.on_attention);
  if (want_attn && !actor.has_cross_attention())
    throw std::invalid_argument("the " + actor.family() +
                                " model has no cross-attention to record (AnyMorph only)");
  if (opt.attention) {
    tr.attn_mean.assign(std::size_t(A) * S, 0.0);
    tr.attn_max.assign(std::size_t(A) * S, 0.0);
  }
  const std::unique_ptr<policy::NetWorkspace> ws = actor.make_workspace();
  core::Rng noise(opt.noise_seed);
  std::vector<float> state(S), act(A), attn(want_attn ? std::size_t(A) * S : 0);
  std::vector<std::vector<double>> action(1, std::vector<double>(A));
  std::vector<sim::StepResult> results(1);
  const sim::StepResult& res = results[0];
  const int only[] = {0};
  envs.start(0, opt.seed);
  auto record_frame = [&](int step) {
    if (opt.frame_every > 0 && step % opt.frame_every == 0) {
      tr.frames.push_back(env.body_kinematics());
      tr.frame_steps.push_back(step);
    }
  };
  record_frame(0);
  while (true) {
    envs.observation_f32(0, state);
    if (!opt.corrupt.empty())
      for (int s = 0; s < S; ++s)
        if (opt.corrupt[s]) state[s] = float(noise.normal());
    actor.forward(*ws, spec.inputs(state.data(), nullptr, 1), act.data());
    if (want_attn) {
      actor.cross_attention_last(*ws, attn.data());
      if (opt.on_attention) opt.on_attention(tr.length, attn);
      if (opt.attention)
        for (std::size_t i = 0; i < attn.size(); ++i) {
          tr.attn_mean[i] += attn[i];
          tr.attn_max[i] = std::max(tr.attn_max[i], double(attn[i]));
        }
    }
    std::copy(act.begin(), act.end(), action[0].begin());
    envs.step_some(only, action, results);
    tr.ret += res.reward;
    ++tr.length;
    record_frame(tr.length);
    if (res.terminated || res.truncated || tr.length >= opt.max_steps) {
      tr.end_reason = res.reason.empty() ? "time limit" : res.reason;
      break;
    }
  }
  if (opt.attention)
    for (double& v : tr.attn_mean) v /= tr.length;
  // The last pose is always kept so that a strip ends where the episode ends.
  if (opt.frame_every > 0 && tr.frame_steps.back() != tr.length) {
    tr.frames.push_back(env.body_kinematics());
    tr.frame_steps.push_back(tr.length);
  }
  return tr;
}

}  // namespace anymorph::rl
