// Per-family environment rules in one place: integration step, frame skip, reward weights,
// termination limits (with the derivation rule for new variants) and reset noise
// (docs/benchmark.md, from Control and integration to Resets and episodes).
#pragma once

#include <limits>
#include <span>
#include <string>

#include "morphologies/morphology.h"

namespace anymorph::sim {

struct Rules {
  double timestep = 0.002;    // s, one physics step
  int frame_skip = 4;         // physics steps per environment step
  double ctrl_cost = 0.001;   // weight of |a|^2 in the reward
  double alive_bonus = 1;     // added every step that does not terminate
  int max_steps = 1000;       // time limit (truncation, not termination)
  int solver_iterations = 8;  // Bullet constraint solver sweeps per physics step
  // Termination: the episode ends when a condition fails. z is root slide z (starts at its ref),
  // ang the root hinge angle.
  double z_lo = -std::numeric_limits<double>::infinity();
  double z_hi = std::numeric_limits<double>::infinity();
  double max_abs_angle = std::numeric_limits<double>::infinity();
  bool bounded_state = false;  // hopper: |(q[2:], qdot)| < 100
  // Reset noise: q += U(-q_noise, q_noise); qdot += qdot_noise * N(0,1) if gaussian, else
  // U(-qdot_noise, qdot_noise).
  double q_noise = 0.005;
  double qdot_noise = 0.005;
  bool gaussian_qdot_noise = false;
  std::string limits_source;  // where z_lo / z_hi came from, for logs and tests

  double dt() const { return timestep * frame_skip; }
};

// The step reward: forward speed of root x over the env step, alive bonus, control cost on
// the action as given (not clipped), as the benchmark's environments compute it.
double step_reward(const Rules& r, double x_before, double x_after, std::span<const double> action);

// Empty while the episode may go on; otherwise why it terminated. q, qdot: (nq).
std::string termination_reason(const Rules& r, std::span<const double> q,
                               std::span<const double> qdot);

// Rules of a morphology's family; walker/hopper variants not in the benchmark table get limits
// derived from their geometry (rules.cpp, sim/README.md).
Rules rules_for(const morph::Morphology& m);

// The derivation rule for a variant not in the table: the lower limit scales with how high the
// root stands (root z at reset minus the lowest geom point in the model pose) relative to the
// template, the window (hi - lo) stays the template's. sim/README.md shows it against the table.
struct ZLimits {
  double lo, hi;
};
ZLimits derive_z_limits(ZLimits template_limits, double template_stand, double variant_stand);

}  // namespace anymorph::sim
