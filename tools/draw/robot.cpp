#include "robot.h"

#include <stdexcept>

#include "sim/env.h"

namespace anymorph::draw {

Scene robot_scene(const morph::Morphology& m, const std::vector<sim::BodyKinematics>& kin,
                  bool names) {
  if (kin.size() != m.bodies.size())
    throw std::invalid_argument("robot_scene: " + std::to_string(kin.size()) + " body poses for " +
                                std::to_string(m.bodies.size()) + " bodies of " + m.name);
  Scene s;
  s.ground_z = 0;  // the MuJoCo floor plane
  for (std::size_t b = 0; b < m.bodies.size(); ++b) {
    const morph::Body& body = m.bodies[b];
    // Limb kinds share a colour, so that the same limb reads alike across variants.
    const Color base = body.limb_type < 0 ? Color{0.35, 0.35, 0.42, 1} : palette(body.limb_type);
    // Lightened, so that outlines and labels stay readable on top.
    const Color fill{0.5 * base.r + 0.5, 0.5 * base.g + 0.5, 0.5 * base.b + 0.5, 0.95};
    const Eigen::Quaterniond& q = kin[b].quat;
    for (const morph::Geom& g : body.geoms) {
      const Eigen::Vector3d c = kin[b].pos + q * Eigen::Vector3d(g.pos[0], g.pos[1], g.pos[2]);
      const Eigen::Quaterniond gq(g.quat[0], g.quat[1], g.quat[2], g.quat[3]);
      const Eigen::Vector3d axis = (q * gq) * Eigen::Vector3d::UnitZ();
      const Eigen::Vector3d a = c - axis * g.half_length, e = c + axis * g.half_length;
      s.shapes.push_back({{a.x(), a.z()}, {e.x(), e.z()}, g.radius, fill});
    }
    if (names) {
      // At the centre of the body's geoms (its frame origin is often a joint shared with others).
      Eigen::Vector3d at = kin[b].pos;
      if (!body.geoms.empty()) {
        at.setZero();
        for (const morph::Geom& g : body.geoms)
          at += kin[b].pos + q * Eigen::Vector3d(g.pos[0], g.pos[1], g.pos[2]);
        at /= double(body.geoms.size());
      }
      s.labels.push_back({{at.x(), at.z()}, body.name});
    }
  }
  return s;
}

std::vector<sim::BodyKinematics> model_pose(const morph::Morphology& m) {
  sim::Env env(m);
  const std::vector<double> q = env.model().qpos0;
  const std::vector<double> qdot(q.size(), 0.0);
  env.set_state(q, qdot);
  return env.body_kinematics();
}

}  // namespace anymorph::draw
