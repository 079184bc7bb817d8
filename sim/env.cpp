#include "sim/env.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "core/rng.h"
#include "morphologies/tokens.h"
#include "sim/observation.h"

namespace anymorph::sim {

Env::Env(const morph::Morphology& m, EnvOptions options)
    : model_(std::make_unique<Model>(compile_model(m))),
      world_(make_engine(*model_, m, options.physics)),
      physics_(options.physics),
      layout_(options.observation),
      obs_tokens_(morph::observation_tokens(m)) {
  const Model& md = *model_;
  const std::vector<int> act = morph::action_tokens(m);
  for (int src : md.motor_source) act_tokens_.push_back(act.at(src));
  q_ = md.qpos0;
  qdot_.assign(md.nq, 0);
  ctrl_.assign(md.nu, 0);
  obs_.assign(morph::kObsPerBody * md.nbody, 0);
  if (obs_tokens_.size() != obs_.size())
    throw std::logic_error("morphology '" + md.name + "': " + std::to_string(obs_tokens_.size()) +
                           " observation tokens for " + std::to_string(obs_.size()) + " values");
  refresh();
}

Env::Env(Env&&) noexcept = default;
Env& Env::operator=(Env&&) noexcept = default;
Env::~Env() = default;

void Env::refresh() {
  world_->kinematics(kin_);
  observe(*model_, layout_, kin_, q_, qdot_, obs_);
}

const std::vector<double>& Env::reset(uint64_t seed) {
  const Model& m = *model_;
  const Rules& r = m.rules;
  core::Rng rng(seed);
  for (int i = 0; i < m.nq; ++i) q_[i] = m.qpos0[i] + rng.symmetric(r.q_noise);
  for (int i = 0; i < m.nq; ++i)
    qdot_[i] = r.gaussian_qdot_noise ? r.qdot_noise * rng.normal() : rng.symmetric(r.qdot_noise);
  world_->set_state(q_, qdot_);
  refresh();
  steps_ = 0;
  done_ = false;
  return obs_;
}

void Env::set_state(std::span<const double> q, std::span<const double> qdot) {
  world_->set_state(q, qdot);
  world_->get_state(q_, qdot_);
  refresh();
  done_ = false;
}

void Env::step(std::span<const double> action, StepResult& out) {
  const Model& m = *model_;
  if (action.size() != static_cast<size_t>(m.nu))
    throw std::invalid_argument("action for '" + m.name + "' has " + std::to_string(action.size()) +
                                " values, expected " + std::to_string(m.nu) + " (one per motor)");
  for (int u = 0; u < m.nu; ++u) {
    if (!std::isfinite(action[u]))
      throw std::invalid_argument("action for '" + m.name + "': value " + std::to_string(u) +
                                  " (motor '" + m.motor_name[u] + "') is not finite");
    ctrl_[u] = std::clamp(action[u], m.ctrl_lo[u], m.ctrl_hi[u]);
  }
  if (done_)
    throw std::logic_error("step() on '" + m.name + "' after its episode ended; call reset()");

  const double x_before = q_[0];
  int substep = 0;
  bool finite = true;
  for (; substep < m.rules.frame_skip && finite; ++substep) finite = world_->step(ctrl_);
  out.truncated = false;
  if (!finite) {
    // The observation keeps the last finite state; the world is restored on reset().
    out.obs = obs_;
    out.reward = 0;
    out.terminated = true;
    out.nonfinite = true;
    out.reason = "non-finite physics state at step " + std::to_string(steps_ + 1) + ", substep " +
                 std::to_string(substep);
    done_ = true;
    return;
  }
  world_->get_state(q_, qdot_);
  refresh();
  ++steps_;
  out.obs = obs_;
  out.nonfinite = false;
  out.reward = step_reward(m.rules, x_before, q_[0], action);
  out.reason = termination_reason(m.rules, q_, qdot_);
  out.terminated = !out.reason.empty();
  if (!out.terminated && steps_ >= m.rules.max_steps) {
    out.truncated = true;
    out.reason = "time limit";
  }
  done_ = out.terminated || out.truncated;
}

StepResult Env::step(std::span<const double> action) {
  StepResult r;
  step(action, r);
  return r;
}

}  // namespace anymorph::sim
