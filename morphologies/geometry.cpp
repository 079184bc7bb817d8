#include "morphologies/geometry.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace anymorph::morph {

Quat quat_mul(const Quat& a, const Quat& b) {
  return {a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
          a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
          a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
          a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]};
}

Quat quat_conj(const Quat& q) {
  return {q[0], -q[1], -q[2], -q[3]};
}

Vec3 quat_rotate(const Quat& q, const Vec3& v) {
  const Quat p = quat_mul(quat_mul(q, {0, v[0], v[1], v[2]}), quat_conj(q));
  return {p[1], p[2], p[3]};
}

Quat quat_from_axis_angle(const Vec3& axis, double angle) {
  const double n = norm(axis);
  const double s = std::sin(angle / 2) / n;
  return {std::cos(angle / 2), axis[0] * s, axis[1] * s, axis[2] * s};
}

Quat quat_z_to(const Vec3& dir) {
  const double n = norm(dir);
  const Vec3 d = scale(dir, 1 / n);
  // axis = z x d, angle = acos(z . d)
  const Vec3 axis{-d[1], d[0], 0};
  const double s = norm(axis);
  if (s < 1e-10) {
    if (d[2] < 0) return {0, 1, 0, 0};
    return {1, 0, 0, 0};
  }
  return quat_from_axis_angle(axis, std::atan2(s, d[2]));
}

Mat3 quat_to_mat(const Quat& q) {
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  return {1 - 2 * (y * y + z * z), 2 * (x * y - w * z),     2 * (x * z + w * y),
          2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
          2 * (x * z - w * y),     2 * (y * z + w * x),     1 - 2 * (x * x + y * y)};
}

Vec3 add(const Vec3& a, const Vec3& b) {
  return {a[0] + b[0], a[1] + b[1], a[2] + b[2]};
}
Vec3 sub(const Vec3& a, const Vec3& b) {
  return {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
}
Vec3 scale(const Vec3& a, double s) {
  return {a[0] * s, a[1] * s, a[2] * s};
}
double dot(const Vec3& a, const Vec3& b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
double norm(const Vec3& a) {
  return std::sqrt(dot(a, a));
}

double geom_volume(const Geom& g) {
  constexpr double pi = std::numbers::pi;
  const double r = g.radius;
  const double sphere = 4.0 / 3.0 * pi * r * r * r;
  if (g.type == GeomType::Sphere) return sphere;
  return pi * r * r * 2 * g.half_length + sphere;
}

Vec3 geom_principal_inertia(const Geom& g, double mass) {
  const double r = g.radius;
  if (g.type == GeomType::Sphere) {
    const double i = 2 * mass * r * r / 5;
    return {i, i, i};
  }
  // Solid capsule: a cylinder of height h plus two hemispheres whose own inertia is shifted
  // along the axis; MuJoCo's split of the mass is by volume.
  const double h = 2 * g.half_length;
  const double sphere_mass = mass * 4 * r / (4 * r + 3 * h);
  const double cyl_mass = mass - sphere_mass;
  const double sphere_i = 2 * sphere_mass * r * r / 5;
  const double perp =
      cyl_mass * (3 * r * r + h * h) / 12 + sphere_i + sphere_mass * h * (3 * r + 2 * h) / 8;
  const double axial = cyl_mass * r * r / 2 + sphere_i;
  return {perp, perp, axial};
}

void compute_inertia_from_geoms(Body& b) {
  b.mass = 0;
  b.com = {0, 0, 0};
  b.inertia = {};
  for (Geom& g : b.geoms) {
    g.mass = g.density * geom_volume(g);
    b.mass += g.mass;
    b.com = add(b.com, scale(g.pos, g.mass));
  }
  if (b.mass <= 0) return;
  b.com = scale(b.com, 1 / b.mass);
  for (const Geom& g : b.geoms) {
    // Rotate the principal tensor into body axes (R D R^T), then shift to the body COM.
    const Mat3 R = quat_to_mat(g.quat);
    const Vec3 d3 = geom_principal_inertia(g, g.mass);
    const Vec3 d = sub(g.pos, b.com);
    const double dd = dot(d, d);
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        double rot = 0;
        for (int k = 0; k < 3; ++k) rot += R[i * 3 + k] * d3[k] * R[j * 3 + k];
        const double shift = g.mass * ((i == j ? dd : 0) - d[i] * d[j]);
        b.inertia[i * 3 + j] += rot + shift;
      }
    }
  }
}

std::vector<Pose> body_world_poses(const Morphology& m) {
  std::vector<Pose> out(m.bodies.size());
  for (size_t i = 0; i < m.bodies.size(); ++i) {
    const Body& b = m.bodies[i];
    if (b.parent < 0) {
      out[i] = {b.pos, b.quat};
    } else {
      const Pose& p = out[static_cast<size_t>(b.parent)];
      out[i].pos = add(p.pos, quat_rotate(p.quat, b.pos));
      out[i].quat = quat_mul(p.quat, b.quat);
    }
  }
  return out;
}

double lowest_point(const Morphology& m) {
  const std::vector<Pose> poses = body_world_poses(m);
  double low = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < m.bodies.size(); ++i) {
    for (const Geom& g : m.bodies[i].geoms) {
      const Vec3 c = add(poses[i].pos, quat_rotate(poses[i].quat, g.pos));
      const Quat q = quat_mul(poses[i].quat, g.quat);
      const Vec3 axis = quat_rotate(q, {0, 0, 1});
      low = std::min(low, c[2] - std::abs(axis[2]) * g.half_length - g.radius);
    }
  }
  return low;
}

double total_mass(const Morphology& m) {
  double s = 0;
  for (const Body& b : m.bodies) s += b.mass;
  return s;
}

}  // namespace anymorph::morph
