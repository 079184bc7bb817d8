#include "sim/observation.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace anymorph::sim {

Observation parse_observation(std::string_view name) {
  if (name == "benchmark") return Observation::benchmark;
  if (name == "restricted") return Observation::restricted;
  throw std::invalid_argument("unknown observation '" + std::string(name) +
                              "' (choose benchmark or restricted)");
}

const char* observation_name(Observation o) {
  return o == Observation::restricted ? "restricted" : "benchmark";
}

Eigen::Vector3d exp_map(const Eigen::Quaterniond& q_in) {
  Eigen::Quaterniond q = q_in.normalized();
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const Eigen::Vector3d v = q.vec();
  const double s = v.norm();
  if (s < 1e-12) return 2 * v;  // small-angle limit of axis * 2 asin(s)
  return v / s * (2 * std::atan2(s, q.w()));
}

void observe(const Model& m, Observation layout, std::span<const BodyKinematics> kin,
             std::span<const double> q, std::span<const double> qdot, std::span<double> out) {
  const double rad2deg = 180 / std::numbers::pi;
  const double torso_x = kin[0].pos.x();
  for (int b = 0; b < m.nbody; ++b) {
    double* o = out.data() + morph::kObsPerBody * b;
    const BodyKinematics& k = kin[b];
    o[0] = k.pos.x() - torso_x;
    o[1] = k.pos.y();
    o[2] = k.pos.z();
    for (int i = 0; i < 3; ++i) o[3 + i] = std::clamp(k.linvel[i], -kVelocityClip, kVelocityClip);
    for (int i = 0; i < 3; ++i) o[6 + i] = k.angvel[i];
    const Eigen::Vector3d e = exp_map(k.quat);
    for (int i = 0; i < 3; ++i) o[9 + i] = e[i];
    for (int i = 0; i < 4; ++i) o[12 + i] = m.limb_type[b] == i ? 1.0 : 0.0;
    if (layout == Observation::restricted) {
      o[16] = q[hinge_dof(b)];
      o[17] = qdot[hinge_dof(b)];
      o[18] = 0;
      continue;
    }
    if (b == 0) {
      o[16] = o[17] = o[18] = 0;
      continue;
    }
    const int d = link_dof(b);
    // An unlimited hinge is treated as ranging over the full turn.
    const double lo = m.limited[d] ? m.range_lo[d] * rad2deg : -180.0;
    const double hi = m.limited[d] ? m.range_hi[d] * rad2deg : 180.0;
    o[16] = (q[d] * rad2deg - lo) / (hi - lo);
    o[17] = (180 + lo) / 360;
    o[18] = (180 + hi) / 360;
  }
}

}  // namespace anymorph::sim
