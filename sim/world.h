// The Bullet world of one robot: a Featherstone multibody on a fixed base (planar root joint,
// one revolute link per body), its floor colliders, joint limits and the per-step passive and
// motor torques. Built once from a Model; set_state / get_state move it without rebuilding.
#pragma once

#include <Eigen/Geometry>
#include <memory>
#include <span>
#include <vector>

#include "sim/engine.h"
#include "sim/model.h"

namespace anymorph::sim {

struct WorldOptions {
  // false: three shortcuts through Bullet's per-step pipeline, each giving the very steps
  // Bullet's own gives, bit for bit (tests compare the two): floor contacts found directly
  // (sim/floor_contact.h) instead of by the broadphase and per-pair dispatch; one floor-friction
  // row per contact in the plane of motion when every hinge turns about world y, instead of a
  // pair clamped to the cone of which one row is idle; the robot as its one simulation island,
  // instead of a union-find and island sort per step. true: Bullet's own pipeline.
  bool bullet_pipeline = false;
};

class World final : public Engine {
 public:
  // `model` must outlive the world.
  explicit World(const Model& model, WorldOptions options = {});
  ~World() override;
  World(const World&) = delete;
  World& operator=(const World&) = delete;

  // q, qdot: (nq) in MuJoCo coordinates (root x, z, angle, then hinges, refs included).
  void set_state(std::span<const double> q, std::span<const double> qdot) override;
  void get_state(std::span<double> q, std::span<double> qdot) const override;

  // One physics step of rules.timestep: spring, damper and motor torques (ctrl: (nu), already
  // clipped to ctrlrange) act for the whole step. Returns false if the state became non-finite.
  bool step(std::span<const double> ctrl) override;

  // out: (nbody) kinematics of the current state.
  void kinematics(std::vector<BodyKinematics>& out) override;

  // Contact points currently touching the floor (for tests and diagnostics).
  int num_contacts() const override;
  // Whether contacts use the one-row planar friction (see WorldOptions).
  bool planar_friction() const;

 private:
  struct Bullet;
  const Model& model_;
  std::unique_ptr<Bullet> bt_;
};

}  // namespace anymorph::sim
