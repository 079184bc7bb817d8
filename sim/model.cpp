#include "sim/model.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>

namespace anymorph::sim {
namespace {

Eigen::Vector3d vec(const morph::Vec3& v) {
  return {v[0], v[1], v[2]};
}
Eigen::Quaterniond quat(const morph::Quat& q) {
  return Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized();
}
Eigen::Matrix3d mat(const morph::Mat3& m) {
  Eigen::Matrix3d r;
  r << m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8];
  return r;
}

[[noreturn]] void fail(const morph::Morphology& m, const std::string& what) {
  throw std::invalid_argument("morphology '" + m.name + "': " + what);
}

bool near(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return (a - b).norm() < 1e-6;
}

// The planar root must be exactly slide x, slide z, hinge +-y (in world axes) so that it maps
// onto Bullet's planar joint.
void check_root(const morph::Morphology& m) {
  const morph::Body& root = m.bodies[0];
  if (root.parent != -1) fail(m, "body 0 '" + root.name + "' must be the root (parent -1)");
  if (root.joints.size() != 3)
    fail(m, "root body '" + root.name + "' must have 3 joints (slide x, slide z, hinge y), has " +
                std::to_string(root.joints.size()));
  const Eigen::Quaterniond q = quat(root.quat);
  const auto& j = root.joints;
  const auto axis = [&](int i) { return Eigen::Vector3d(q * vec(j[i].axis).normalized()); };
  if (j[0].type != morph::JointType::Slide || !near(axis(0), {1, 0, 0}))
    fail(m, "root joint '" + j[0].name + "' must be a slide along world x");
  if (j[1].type != morph::JointType::Slide || !near(axis(1), {0, 0, 1}))
    fail(m, "root joint '" + j[1].name + "' must be a slide along world z");
  if (j[2].type != morph::JointType::Hinge ||
      !(near(axis(2), {0, 1, 0}) || near(axis(2), {0, -1, 0})))
    fail(m, "root joint '" + j[2].name + "' must be a hinge about world y");
}

// The model's name, rules and sizes, every per-body and per-dof array at its size.
Model allocate_model(const morph::Morphology& m) {
  Model md;
  md.name = m.name;
  md.family = m.family;
  md.rules = rules_for(m);
  md.nbody = static_cast<int>(m.bodies.size());
  md.nq = kRootDofs + md.nbody - 1;
  md.gravity = vec(m.option.gravity);
  if (!md.gravity.allFinite()) fail(m, "gravity is not finite");

  const int nb = md.nbody;
  md.parent.resize(nb);
  md.body_name.resize(nb);
  md.body_pos.resize(nb);
  md.body_quat.resize(nb);
  md.joint_anchor.resize(nb);
  md.joint_axis.resize(nb);
  md.link.resize(nb);
  md.geoms.resize(nb);
  md.contact.resize(nb);
  md.limb_type.resize(nb);
  md.dof_name.resize(md.nq);
  md.qpos0.assign(md.nq, 0);
  md.stiffness.assign(md.nq, 0);
  md.damping.assign(md.nq, 0);
  md.armature.assign(md.nq, 0);
  md.limited.assign(md.nq, 0);
  md.range_lo.assign(md.nq, 0);
  md.range_hi.assign(md.nq, 0);
  md.dof_inertia.assign(md.nq, 0);
  md.limit_softness.resize(md.nq);
  md.dof_invweight.assign(md.nq, 0);
  return md;
}

// Body b: its frame, its hinge, its link frame (armature folded in) and its floor colliders.
void compile_body(const morph::Morphology& m, int b, Model& md) {
  const morph::Body& body = m.bodies[b];
  if (b > 0 && (body.parent < 0 || body.parent >= b))
    fail(m, "body '" + body.name + "' has parent " + std::to_string(body.parent) +
                ", expected an earlier body (pre-order)");
  if (b > 0 && (body.joints.size() != 1 || body.joints[0].type != morph::JointType::Hinge))
    fail(m, "body '" + body.name + "' must carry exactly one hinge joint");
  if (!(body.mass >= 0) || !std::isfinite(body.mass))
    fail(m, "body '" + body.name + "' has invalid mass");
  md.parent[b] = body.parent;
  md.body_name[b] = body.name;
  md.body_pos[b] = vec(body.pos);
  md.body_quat[b] = quat(body.quat);
  md.limb_type[b] = body.limb_type;
  const morph::Joint& hinge = b == 0 ? body.joints[2] : body.joints[0];
  md.joint_anchor[b] = vec(hinge.pos);
  md.joint_axis[b] = vec(hinge.axis).normalized();
  if (!md.joint_axis[b].allFinite()) fail(m, "joint '" + hinge.name + "' has a zero axis");

  // Armature folded into the link inertia about the hinge axis (sim/README.md: "Armature").
  Eigen::Matrix3d inertia = mat(body.inertia);
  if (!(hinge.armature >= 0)) fail(m, "joint '" + hinge.name + "' has negative armature");
  inertia += hinge.armature * md.joint_axis[b] * md.joint_axis[b].transpose();
  inertia = 0.5 * (inertia + inertia.transpose());
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(inertia);
  Eigen::Matrix3d axes = eig.eigenvectors();
  if (axes.determinant() < 0) axes.col(2) = -axes.col(2);
  LinkFrame& lf = md.link[b];
  lf.mass = body.mass;
  lf.com = vec(body.com);
  lf.principal = Eigen::Quaterniond(axes).normalized();
  lf.inertia = eig.eigenvalues().cwiseMax(0.0);

  for (const morph::Geom& g : body.geoms) {
    const bool touches_floor =
        (g.contype & m.floor.conaffinity) != 0 || (m.floor.contype & g.conaffinity) != 0;
    if (!touches_floor) continue;
    if (!(g.radius > 0))
      fail(m, "geom '" + g.name + "' in body '" + body.name + "' has radius <= 0");
    ColliderGeom c;
    c.type = g.type;
    c.pos = vec(g.pos);
    c.quat = quat(g.quat);
    c.radius = g.radius;
    c.half_length = g.type == morph::GeomType::Capsule ? g.half_length : 0;
    // MuJoCo combines two geoms' friction by taking the larger.
    c.friction = std::max(g.friction[0], m.floor.friction[0]);
    // condim 1 on both sides: a frictionless contact (MuJoCo takes the larger condim).
    if (std::max(g.condim, m.floor.condim) == 1) c.friction = 0;
    if (md.geoms[b].empty()) {
      ContactSoftness& s = md.contact[b];
      s.timeconst = 0.5 * (g.solref[0] + m.floor.solref[0]);
      s.dampratio = 0.5 * (g.solref[1] + m.floor.solref[1]);
      for (int k = 0; k < 5; ++k) s.solimp[k] = 0.5 * (g.solimp[k] + m.floor.solimp[k]);
      s.margin = std::max(g.margin, m.floor.margin);
    }
    md.geoms[b].push_back(c);
  }
}

// Generalised coordinates: the root's three, then one hinge per body.
void compile_dofs(const morph::Morphology& m, Model& md) {
  const auto set_dof = [&](int d, const morph::Joint& j, bool allow_limit) {
    md.dof_name[d] = j.name;
    md.qpos0[d] = j.ref;
    md.stiffness[d] = j.stiffness;
    md.damping[d] = j.damping;
    md.armature[d] = j.armature;
    if (!(j.stiffness >= 0) || !(j.damping >= 0))
      fail(m, "joint '" + j.name + "' has negative stiffness or damping");
    if (allow_limit && j.limited) {
      if (!(j.range_hi > j.range_lo)) fail(m, "joint '" + j.name + "' has an empty range");
      md.limited[d] = 1;
      md.range_lo[d] = j.range_lo;
      md.range_hi[d] = j.range_hi;
      ContactSoftness& s = md.limit_softness[d];
      s.timeconst = j.solreflimit[0];
      s.dampratio = j.solreflimit[1];
      std::copy(j.solimplimit.begin(), j.solimplimit.end(), s.solimp.begin());
    }
  };
  for (int d = 0; d < kRootDofs; ++d) set_dof(d, m.bodies[0].joints[d], false);
  for (int b = 1; b < md.nbody; ++b) set_dof(link_dof(b), m.bodies[b].joints[0], true);
  md.root_axis_sign = (quat(m.bodies[0].quat) * md.joint_axis[0]).y() > 0 ? 1 : -1;
}

// The inertia each dof sees at the model pose: the total mass for the root slides, for a hinge
// its rigid subtree's inertia about the axis plus armature.
void compile_dof_inertia(const morph::Morphology& m, Model& md) {
  const int nb = md.nbody;
  const ModelPose pose = model_pose(md);
  const std::vector<Eigen::Quaterniond>& wq = pose.quat;
  const std::vector<Eigen::Vector3d>& wp = pose.pos;
  double total_mass = 0;
  for (int b = 0; b < nb; ++b) total_mass += md.link[b].mass;
  if (!(total_mass > 0)) fail(m, "has no mass");
  md.dof_inertia[0] = md.dof_inertia[1] = total_mass;
  for (int b = 0; b < nb; ++b) {
    const Eigen::Vector3d u = wq[b] * md.joint_axis[b];
    const Eigen::Vector3d a = wp[b] + wq[b] * md.joint_anchor[b];
    double inertia = md.armature[hinge_dof(b)];
    for (int k = b; k < nb; ++k) {
      bool in_subtree = false;
      for (int x = k; x != -1; x = md.parent[x])
        if (x == b) in_subtree = true;
      if (!in_subtree) continue;
      const Eigen::Matrix3d R = wq[k].toRotationMatrix();
      const Eigen::Matrix3d Iw = R * mat(m.bodies[k].inertia) * R.transpose();
      const Eigen::Vector3d c = wp[k] + wq[k] * md.link[k].com;
      inertia += u.dot(Iw * u) + md.link[k].mass * (c - a).cross(u).squaredNorm();
    }
    if (b > 0 && !(inertia > 1e-12))
      fail(m, "body '" + md.body_name[b] + "' and its subtree have no inertia about joint '" +
                  md.dof_name[link_dof(b)] + "'");
    md.dof_inertia[hinge_dof(b)] = inertia;
  }
}

// MuJoCo's body_invweight0 (translational) and dof_invweight0 at the model pose (mj_setConst):
// M from the bodies' COM Jacobians plus armature on its diagonal; per body trace(J M^-1 J') / 3
// of its COM's translation Jacobian, per dof (M^-1)_dd. Matrix-vector work only (nq <= ~16).
void compile_invweight(const morph::Morphology& m, Model& md) {
  const int nb = md.nbody, nq = md.nq;
  const ModelPose pose = model_pose(md);
  // Per body: the COM's translation Jacobian (3 x nq) and its angular one.
  std::vector<Eigen::Matrix3Xd> jl(nb, Eigen::Matrix3Xd::Zero(3, nq)), ja = jl;
  std::vector<Eigen::Matrix3d> Iw(nb);
  for (int k = 0; k < nb; ++k) {
    const Eigen::Matrix3d R = pose.quat[k].toRotationMatrix();
    Iw[k] = R * mat(m.bodies[k].inertia) * R.transpose();
    const Eigen::Vector3d c = pose.pos[k] + pose.quat[k] * md.link[k].com;
    jl[k](0, 0) = 1;  // root slide x
    jl[k](2, 1) = 1;  // root slide z
    for (int j = k; j != -1; j = md.parent[j]) {
      const int d = hinge_dof(j);
      const Eigen::Vector3d u = pose.quat[j] * md.joint_axis[j];
      const Eigen::Vector3d a = pose.pos[j] + pose.quat[j] * md.joint_anchor[j];
      ja[k].col(d) = u;
      jl[k].col(d) = u.cross(c - a);
    }
  }
  // M, then its Cholesky factor L (M = L L', row-major nq x nq) in place.
  std::vector<double> L(static_cast<size_t>(nq) * nq, 0.0);
  const auto at = [&](int i, int j) -> double& { return L[static_cast<size_t>(i) * nq + j]; };
  for (int k = 0; k < nb; ++k)
    for (int i = 0; i < nq; ++i)
      for (int j = 0; j < nq; ++j)
        at(i, j) += md.link[k].mass * jl[k].col(i).dot(jl[k].col(j)) +
                    ja[k].col(i).dot(Iw[k] * ja[k].col(j));
  for (int d = 0; d < nq; ++d) at(d, d) += md.armature[d];
  for (int j = 0; j < nq; ++j) {
    for (int k = 0; k < j; ++k) at(j, j) -= at(j, k) * at(j, k);
    if (!(at(j, j) > 0)) fail(m, "has a singular mass matrix at its model pose");
    at(j, j) = std::sqrt(at(j, j));
    for (int i = j + 1; i < nq; ++i) {
      for (int k = 0; k < j; ++k) at(i, j) -= at(i, k) * at(j, k);
      at(i, j) /= at(j, j);
    }
  }
  // x' M^-1 x = |L^-1 x|^2.
  std::vector<double> y(nq);
  const auto quad = [&](const std::vector<double>& x) {
    double r = 0;
    for (int i = 0; i < nq; ++i) {
      double v = x[i];
      for (int k = 0; k < i; ++k) v -= at(i, k) * y[k];
      y[i] = v / at(i, i);
      r += y[i] * y[i];
    }
    return r;
  };
  std::vector<double> x(nq);
  md.invweight.assign(nb, 0);
  for (int k = 0; k < nb; ++k) {
    double trace = 0;
    for (int r = 0; r < 3; ++r) {
      for (int i = 0; i < nq; ++i) x[i] = jl[k](r, i);
      trace += quad(x);
    }
    md.invweight[k] = trace / 3;
  }
  for (int d = 0; d < nq; ++d) {
    std::fill(x.begin(), x.end(), 0.0);
    x[d] = 1;
    md.dof_invweight[d] = quad(x);
  }
}

// Motors in template order (the action order), each on a non-root hinge.
void compile_motors(const morph::Morphology& m, Model& md) {
  std::vector<int> order(m.motors.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return m.motors[a].template_index < m.motors[b].template_index;
  });
  const double inf = std::numeric_limits<double>::infinity();
  for (int i : order) {
    const morph::Motor& mo = m.motors[i];
    int dof = -1;
    for (int b = 1; b < md.nbody; ++b)
      if (m.bodies[b].joints[0].name == mo.joint) dof = link_dof(b);
    if (dof < 0)
      fail(m, "motor '" + mo.name + "' drives '" + mo.joint + "', which is not a non-root hinge");
    if (!std::isfinite(mo.gear)) fail(m, "motor '" + mo.name + "' has a non-finite gear");
    if (mo.ctrllimited && !(mo.ctrl_hi >= mo.ctrl_lo))
      fail(m, "motor '" + mo.name + "' has an empty ctrlrange");
    md.motor_dof.push_back(dof);
    md.gear.push_back(mo.gear);
    md.ctrl_lo.push_back(mo.ctrllimited ? mo.ctrl_lo : -inf);
    md.ctrl_hi.push_back(mo.ctrllimited ? mo.ctrl_hi : inf);
    md.motor_name.push_back(mo.name);
    md.motor_source.push_back(i);
  }
  md.nu = static_cast<int>(md.motor_dof.size());
}

}  // namespace

ModelPose model_pose(const Model& m) {
  ModelPose pose;
  pose.quat.resize(m.nbody);
  pose.pos.resize(m.nbody);
  for (int i = 0; i < m.nbody; ++i) {
    const int p = m.parent[i];
    pose.quat[i] = p < 0 ? m.body_quat[i] : pose.quat[p] * m.body_quat[i];
    pose.pos[i] = p < 0 ? m.body_pos[i] : pose.pos[p] + pose.quat[p] * m.body_pos[i];
  }
  return pose;
}

Model compile_model(const morph::Morphology& m) {
  if (m.bodies.empty()) fail(m, "has no bodies");
  check_root(m);
  Model md = allocate_model(m);
  for (int b = 0; b < md.nbody; ++b) compile_body(m, b, md);
  compile_dofs(m, md);
  compile_dof_inertia(m, md);
  compile_invweight(m, md);
  compile_motors(m, md);
  return md;
}

}  // namespace anymorph::sim
