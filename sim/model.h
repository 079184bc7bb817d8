// The simulation model: everything about a robot that does not change while it moves, compiled
// once from a morph::Morphology. MuJoCo's convention is kept for generalised coordinates: q holds
// the three root coordinates (slide x, slide z, hinge y) followed by one hinge angle per non-root
// body in pre-order, each in the file's units (metres, radians) including its `ref`.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <string>
#include <vector>

#include "morphologies/morphology.h"
#include "sim/rules.h"

namespace anymorph::sim {

// How one body becomes one Bullet link: Featherstone links live in their principal-axes frame
// at the centre of mass, so each body carries the rotation from that frame to its own.
struct LinkFrame {
  Eigen::Vector3d com;           // (3) centre of mass in the body frame
  Eigen::Quaterniond principal;  // rotation principal-axes frame -> body frame
  Eigen::Vector3d inertia;       // (3) principal moments about the COM, armature included
  double mass = 0;               // kg
};

struct ColliderGeom {
  morph::GeomType type = morph::GeomType::Capsule;
  Eigen::Vector3d pos;      // (3) centre in the body frame
  Eigen::Quaterniond quat;  // axis (local z) orientation in the body frame
  double radius = 0;
  double half_length = 0;  // 0 for spheres
  double friction = 1;     // sliding friction against the floor (MuJoCo: max of the two)
};

// MuJoCo's softness of a contact between a body's geom and the floor, mixed as MuJoCo mixes two
// geoms (solmix 1 each: the mean of solref and of solimp; the larger margin). world.cpp turns it
// into the rows of Bullet's solver (sim/README.md, Contacts).
struct ContactSoftness {
  double timeconst = 0.02;  // solref[0], s
  double dampratio = 1;     // solref[1]
  std::array<double, 5> solimp{0.9, 0.95, 0.001, 0.5, 2};
  double margin = 0;  // m: the contact acts from this distance on
};

// q's layout: the root's kRootDofs coordinates (slide x, slide z, hinge y), then the hinge of each
// non-root body b in pre-order, which is also Bullet link b (world.cpp).
inline constexpr int kRootDofs = 3;
// q index of the hinge of non-root body (Bullet link) b >= 1.
constexpr int link_dof(int b) {
  return b + kRootDofs - 1;
}
// The body (Bullet link) whose hinge is q[d], for a non-root hinge d >= kRootDofs.
constexpr int dof_link(int d) {
  return d - (kRootDofs - 1);
}
// q index of body b's hinge, the root's (its hinge y, q[2]) included.
constexpr int hinge_dof(int b) {
  return b == 0 ? kRootDofs - 1 : link_dof(b);
}

struct Model {
  std::string name;    // morphology name
  std::string family;  // cheetah / walker / humanoid / hopper / custom
  Rules rules;         // timestep, frame skip, reward, termination, reset noise

  int nbody = 0;            // bodies, pre-order; body 0 is the root
  int nq = 0;               // generalised coordinates = kRootDofs + nbody - 1
  int nu = 0;               // motors = action size
  Eigen::Vector3d gravity;  // (3) m/s^2

  // Per body (nbody).
  std::vector<int> parent;  // -1 for the root
  std::vector<std::string> body_name;
  std::vector<Eigen::Vector3d> body_pos;      // frame origin in the parent's body frame
  std::vector<Eigen::Quaterniond> body_quat;  // frame orientation relative to the parent
  std::vector<Eigen::Vector3d> joint_anchor;  // hinge anchor in the body frame (root: rooty's)
  std::vector<Eigen::Vector3d> joint_axis;    // hinge axis in the body frame (root: rooty's)
  std::vector<LinkFrame> link;
  std::vector<std::vector<ColliderGeom>> geoms;  // only geoms that can touch the floor
  // The softness of the body's floor contacts: its first floor geom's (Bullet has one collider
  // per body; a body's geoms share their family's defaults in every benchmark body).
  std::vector<ContactSoftness> contact;
  // MuJoCo's body_invweight0, translational: the mean diagonal of J M^-1 J' at the body's COM in
  // the model pose (M with armature on its diagonal): the scale of a contact's regulariser.
  std::vector<double> invweight;
  std::vector<int> limb_type;  // 0..3 or -1 (docs/benchmark.md, Observations)

  // Per generalised coordinate (nq).
  std::vector<std::string> dof_name;
  std::vector<double> qpos0;      // the joint's `ref`: its value in the model pose
  std::vector<double> stiffness;  // N m / rad towards qpos 0 (MuJoCo's default springref)
  std::vector<double> damping;    // N m s / rad
  std::vector<double> armature;   // kg m^2, folded into the link inertia (see sim/README.md)
  std::vector<char> limited;      // hinge range enforced
  std::vector<double> range_lo;   // radians, same frame as q
  std::vector<double> range_hi;
  // The limit's softness (solreflimit, solimplimit; margin 0) and MuJoCo's dof_invweight0, the
  // joint's (M^-1)_dd in the model pose, which scales the limit row's regulariser.
  std::vector<ContactSoftness> limit_softness;
  std::vector<double> dof_invweight;
  // Inertia about each hinge of the rigid subtree below it plus armature, at the model pose:
  // the scale of the implicit damping correction (world.cpp). 0 for root slides.
  std::vector<double> dof_inertia;

  // Per motor (nu), in template order: the action order.
  std::vector<int> motor_dof;  // index into q
  std::vector<double> gear;
  std::vector<double> ctrl_lo;  // action clip range (-inf/inf when not ctrllimited)
  std::vector<double> ctrl_hi;
  std::vector<std::string> motor_name;
  std::vector<int> motor_source;  // index of the motor in Morphology::motors

  double root_axis_sign = 1;  // +1 if rooty turns about +y, -1 about -y
};

// The world frames of every body at the model pose (q = qpos0).
struct ModelPose {
  std::vector<Eigen::Quaterniond> quat;  // (nbody) body frame orientation in the world
  std::vector<Eigen::Vector3d> pos;      // (nbody) body frame origin in the world
};
ModelPose model_pose(const Model& m);

// Compiles a morphology; throws std::invalid_argument naming the morphology and the body or
// joint when it is outside what the planar simulator supports.
Model compile_model(const morph::Morphology& m);

}  // namespace anymorph::sim
