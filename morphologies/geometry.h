// Small rigid-body helpers shared by the parser, the variant operations and the simulator:
// quaternion algebra, MuJoCo's inertia-from-geoms, forward kinematics of the model pose.
#pragma once

#include <vector>

#include "morphologies/morphology.h"

namespace anymorph::morph {

// Quaternions are (w, x, y, z); all functions expect unit quaternions unless stated.
Quat quat_mul(const Quat& a, const Quat& b);
Quat quat_conj(const Quat& q);
Vec3 quat_rotate(const Quat& q, const Vec3& v);
// Rotation of `angle` radians about `axis` (need not be unit; must be non-zero).
Quat quat_from_axis_angle(const Vec3& axis, double angle);
// The minimal rotation taking +z onto `dir` (MuJoCo's convention, 180 deg about x for -z).
Quat quat_z_to(const Vec3& dir);
// Row-major 3x3 rotation matrix of q.
Mat3 quat_to_mat(const Quat& q);

Vec3 add(const Vec3& a, const Vec3& b);
Vec3 sub(const Vec3& a, const Vec3& b);
Vec3 scale(const Vec3& a, double s);
double dot(const Vec3& a, const Vec3& b);
double norm(const Vec3& a);

// Volume of a geom (capsule = cylinder + sphere).
double geom_volume(const Geom& g);
// Principal moments (x, y, z about the geom's own axes, z = capsule axis) of a geom of mass
// `mass`, exactly as MuJoCo's mjCGeom::SetInertia computes them for solid capsules/spheres.
Vec3 geom_principal_inertia(const Geom& g, double mass);
// Fills every geom's `mass` and the body's mass, COM and full inertia tensor about the COM (body
// axes) by the parallel-axis theorem, as MuJoCo's inertiafromgeom does.
void compute_inertia_from_geoms(Body& b);

// World pose of every body frame in the model pose (all joints at their `ref`, which is how the
// file places them), in body order.
struct Pose {
  Vec3 pos{0, 0, 0};
  Quat quat{1, 0, 0, 0};
};
std::vector<Pose> body_world_poses(const Morphology& m);
// Lowest world z reached by any geom surface in the model pose.
double lowest_point(const Morphology& m);
// Sum of body masses.
double total_mass(const Morphology& m);

}  // namespace anymorph::morph
