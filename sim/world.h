// The Bullet world of one robot: a Featherstone multibody on a fixed base (planar root joint,
// one revolute link per body), its floor colliders, joint limits and the per-step passive and
// motor torques. Built once from a Model; set_state / get_state move it without rebuilding.
#pragma once

#include <Eigen/Geometry>
#include <memory>
#include <span>
#include <vector>

#include "sim/model.h"

namespace anymorph::sim {

// World-frame kinematics of one body frame (the MJCF body frame, not the link's COM frame).
struct BodyKinematics {
  Eigen::Vector3d pos;      // (3) frame origin, world
  Eigen::Vector3d linvel;   // (3) velocity of that origin, world
  Eigen::Vector3d angvel;   // (3) angular velocity, world
  Eigen::Quaterniond quat;  // frame orientation, world
};

struct WorldOptions {
  // Floor friction as one row along the floor in the plane of motion when every hinge turns
  // about world y: the step Bullet's pair of rows clamped to the friction cone gives, to
  // rounding, with one row fewer per contact. false: Bullet's own pair (the tests compare them).
  bool planar_friction = true;
  // Floor contacts found directly (sim/floor_contact.h: the points and manifolds Bullet's
  // convex-plane pass makes, bit for bit) instead of by Bullet's broadphase and dispatch.
  bool direct_floor_contacts = true;
};

class World {
 public:
  // `model` must outlive the world.
  explicit World(const Model& model, WorldOptions options = {});
  ~World();
  World(const World&) = delete;
  World& operator=(const World&) = delete;

  // q, qdot: (nq) in MuJoCo coordinates (root x, z, angle, then hinges, refs included).
  void set_state(std::span<const double> q, std::span<const double> qdot);
  void get_state(std::span<double> q, std::span<double> qdot) const;

  // One physics step of rules.timestep: spring, damper and motor torques (ctrl: (nu), already
  // clipped to ctrlrange) act for the whole step. Returns false if the state became non-finite.
  bool step(std::span<const double> ctrl);

  // out: (nbody) kinematics of the current state.
  void kinematics(std::vector<BodyKinematics>& out);

  // Contact points currently touching the floor (for tests and diagnostics).
  int num_contacts() const;
  // Whether contacts use the one-row planar friction (WorldOptions::planar_friction).
  bool planar_friction() const;

 private:
  struct Bullet;
  const Model& model_;
  std::unique_ptr<Bullet> bt_;
};

}  // namespace anymorph::sim
