// The MuJoCo world of one robot: MuJoCo 2.2 loads the MJCF that morph::write_mjcf gives for the
// morphology (timestep, integrator, contact softness and all), so it runs the benchmark's own
// physics. Only the state mapping lives here; the observation, reward and termination above it
// are the ones Bullet's world feeds (sim/env.cpp).
#pragma once

#include <memory>
#include <span>
#include <vector>

#include "morphologies/morphology.h"
#include "sim/engine.h"
#include "sim/model.h"

namespace anymorph::sim {

class MujocoWorld final : public Engine {
 public:
  // `model` must outlive the world. Throws std::invalid_argument naming the morphology when
  // MuJoCo refuses the file or its bodies, coordinates or motors do not line up with `model`.
  MujocoWorld(const Model& model, const morph::Morphology& m);
  ~MujocoWorld() override;
  MujocoWorld(const MujocoWorld&) = delete;
  MujocoWorld& operator=(const MujocoWorld&) = delete;

  void set_state(std::span<const double> q, std::span<const double> qdot) override;
  void get_state(std::span<double> q, std::span<double> qdot) const override;
  bool step(std::span<const double> ctrl) override;
  void kinematics(std::vector<BodyKinematics>& out) override;
  int num_contacts() const override;

 private:
  struct Mj;
  const Model& model_;
  std::unique_ptr<Mj> mj_;
};

}  // namespace anymorph::sim
