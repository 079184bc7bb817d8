// The benchmark observation (docs/benchmark.md, Observations): 19 values per body, bodies in
// pre-order.
#pragma once

#include <Eigen/Geometry>
#include <span>

#include "morphologies/tokens.h"
#include "sim/model.h"
#include "sim/world.h"

namespace anymorph::sim {

inline constexpr double kVelocityClip = 10;  // linear velocity entries clip to [-10, 10]

// Axis x angle of a rotation, angle in [0, pi] (q and -q give the same value).
Eigen::Vector3d exp_map(const Eigen::Quaterniond& q);

// out: (19 * nbody). kin: (nbody) from World::kinematics, q: (nq) the same state.
void observe(const Model& m, std::span<const BodyKinematics> kin, std::span<const double> q,
             std::span<double> out);

}  // namespace anymorph::sim
