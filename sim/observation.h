// The benchmark observation (docs/benchmark.md, Observations): 19 values per body, bodies in
// pre-order.
#pragma once

#include <Eigen/Geometry>
#include <span>
#include <string_view>

#include "morphologies/tokens.h"
#include "sim/model.h"
#include "sim/world.h"

namespace anymorph::sim {

inline constexpr double kVelocityClip = 10;  // linear velocity entries clip to [-10, 10]

// What the last three of a body's 19 values hold. The benchmark's are constant but for the angle;
// the authors' AnyMorph runs (their --use_restricted_obs) give the joint's raw angle and velocity
// instead, because a token policy cannot pair two bodies' angular velocities into a joint's
// without being told which bodies a joint connects.
enum class Observation {
  benchmark,   // angle normalised to the joint's range, then the range; the torso's all 0
  restricted,  // angle (rad) and angular velocity (rad/s) of the body's hinge, then 0; the
               // torso's are its pitch hinge's (q[2], qdot[2])
};
// "benchmark" or "restricted"; throws std::invalid_argument naming the choices otherwise.
Observation parse_observation(std::string_view name);
const char* observation_name(Observation o);

// Axis x angle of a rotation, angle in [0, pi] (q and -q give the same value).
Eigen::Vector3d exp_map(const Eigen::Quaterniond& q);

// out: (19 * nbody). kin: (nbody) from World::kinematics; q, qdot: (nq) the same state.
void observe(const Model& m, Observation layout, std::span<const BodyKinematics> kin,
             std::span<const double> q, std::span<const double> qdot, std::span<double> out);

}  // namespace anymorph::sim
