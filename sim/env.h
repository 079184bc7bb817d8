// A Gymnasium-like environment over one robot: reset(seed) -> obs, step(action) -> {obs, reward,
// terminated, truncated}. The Model (what the robot is) is compiled once; the state (q, qdot,
// controls, observation) is what reset and step change.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "morphologies/morphology.h"
#include "sim/engine.h"
#include "sim/model.h"
#include "sim/observation.h"
#include "sim/physics.h"

namespace anymorph::sim {

struct StepResult {
  std::vector<double> obs;  // (obs_size) after the step; the last finite one if nonfinite
  double reward = 0;
  bool terminated = false;  // a terminal state (fell, or non-finite physics)
  bool truncated = false;   // time limit reached without terminating: not terminal for TD3
  bool nonfinite = false;   // physics produced NaN/inf; the episode was ended
  std::string reason;       // why the episode ended ("" while it goes on)
};

struct EnvOptions {
  Physics physics = Physics::bullet;
  Observation observation = Observation::benchmark;
};

class Env {
 public:
  explicit Env(const morph::Morphology& m, EnvOptions options = {});
  Env(Env&&) noexcept;
  Env& operator=(Env&&) noexcept;
  ~Env();

  const Model& model() const { return *model_; }
  const std::string& name() const { return model_->name; }
  Physics physics() const { return physics_; }
  Observation observation_layout() const { return layout_; }
  int obs_size() const { return static_cast<int>(obs_.size()); }
  int act_size() const { return model_->nu; }
  // One token per observation value (19 per body) and per action value (template order).
  const std::vector<int>& obs_tokens() const { return obs_tokens_; }
  const std::vector<int>& act_tokens() const { return act_tokens_; }

  // Model pose plus the family's reset noise drawn from `seed`; returns the observation.
  const std::vector<double>& reset(uint64_t seed);
  // action: (act_size), finite; values are clipped to each motor's ctrlrange. Throws
  // std::invalid_argument on a wrong size or non-finite value, std::logic_error if the episode
  // has ended (call reset()).
  void step(std::span<const double> action, StepResult& out);
  StepResult step(std::span<const double> action);

  // Scripted states, for tests and tools: q, qdot (nq) in MuJoCo coordinates. Recomputes the
  // observation and clears the episode's end.
  void set_state(std::span<const double> q, std::span<const double> qdot);
  std::span<const double> q() const { return q_; }
  std::span<const double> qdot() const { return qdot_; }
  const std::vector<double>& observation() const { return obs_; }
  const std::vector<BodyKinematics>& body_kinematics() const { return kin_; }
  int elapsed_steps() const { return steps_; }
  bool done() const { return done_; }
  int num_contacts() const { return world_->num_contacts(); }

 private:
  void refresh();

  std::unique_ptr<Model> model_;  // heap-held so the world's reference survives a move
  std::unique_ptr<Engine> world_;
  Physics physics_ = Physics::bullet;
  Observation layout_ = Observation::benchmark;
  std::vector<int> obs_tokens_, act_tokens_;
  // State.
  std::vector<double> q_, qdot_;     // (nq)
  std::vector<double> ctrl_;         // (nu) clipped action of the current step
  std::vector<BodyKinematics> kin_;  // (nbody) derived from q_, qdot_
  std::vector<double> obs_;          // (19 nbody) derived from kin_, q_, qdot_
  int steps_ = 0;
  bool done_ = false;
};

}  // namespace anymorph::sim
