// A robot's side view as a draw::Scene: every geom of the morphology placed by the simulator's
// body poses and projected onto the x-z plane (a capsule's projection is a stadium of the same
// radius around its projected segment; a sphere's is a circle).
#pragma once

#include <vector>

#include "draw.h"
#include "morphologies/morphology.h"
#include "sim/world.h"

namespace anymorph::draw {

// kin: (nbody) world poses of the body frames, as sim::Env::body_kinematics() gives them.
Scene robot_scene(const morph::Morphology& m, const std::vector<sim::BodyKinematics>& kin,
                  bool names);

// The model pose (every joint at its reference value, at rest).
std::vector<sim::BodyKinematics> model_pose(const morph::Morphology& m);

}  // namespace anymorph::draw
