// What an environment needs from a physics engine: move the robot to a state, step it under
// clipped controls, and report its state and body-frame kinematics. Bullet (world.h) and MuJoCo
// (mujoco_world.h) implement it; the observation, reward and termination code above it is shared.
#pragma once

#include <Eigen/Geometry>
#include <memory>
#include <span>
#include <vector>

#include "morphologies/morphology.h"
#include "sim/model.h"
#include "sim/physics.h"

namespace anymorph::sim {

// World-frame kinematics of one body frame (the MJCF body frame, not the link's COM frame).
struct BodyKinematics {
  Eigen::Vector3d pos;      // (3) frame origin, world
  Eigen::Vector3d linvel;   // (3) velocity of that origin, world
  Eigen::Vector3d angvel;   // (3) angular velocity, world
  Eigen::Quaterniond quat;  // frame orientation, world
};

class Engine {
 public:
  virtual ~Engine() = default;
  // q, qdot: (nq) in MuJoCo coordinates (root x, z, angle, then hinges, refs included).
  virtual void set_state(std::span<const double> q, std::span<const double> qdot) = 0;
  virtual void get_state(std::span<double> q, std::span<double> qdot) const = 0;
  // One physics step of rules.timestep under ctrl (nu), already clipped to ctrlrange. Returns
  // false if the state became non-finite.
  virtual bool step(std::span<const double> ctrl) = 0;
  // out: (nbody) kinematics of the current state.
  virtual void kinematics(std::vector<BodyKinematics>& out) = 0;
  // Contact points currently touching the floor (for tests and diagnostics).
  virtual int num_contacts() const = 0;
};

// The engine for `physics` over `model` (which must outlive it), compiled from `m`; MuJoCo
// loads the MJCF that morph::write_mjcf gives for `m`. Throws std::runtime_error when the backend
// is not built, std::invalid_argument when the engine refuses the robot.
std::unique_ptr<Engine> make_engine(const Model& model, const morph::Morphology& m,
                                    Physics physics);

}  // namespace anymorph::sim
