#include "sim/world.h"

#include <BulletDynamics/Featherstone/btMultiBody.h>
#include <BulletDynamics/Featherstone/btMultiBodyConstraint.h>
#include <BulletDynamics/Featherstone/btMultiBodyConstraintSolver.h>
#include <BulletDynamics/Featherstone/btMultiBodyDynamicsWorld.h>
#include <BulletDynamics/Featherstone/btMultiBodyInplaceSolverIslandCallback.h>
#include <BulletDynamics/Featherstone/btMultiBodyLinkCollider.h>
#include <btBulletDynamicsCommon.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>

#include "sim/floor_contact.h"

namespace anymorph::sim {
namespace {

constexpr int kFloorGroup = 1;
constexpr int kRobotGroup = 2;

btVector3 bt(const Eigen::Vector3d& v) {
  return {v.x(), v.y(), v.z()};
}
btQuaternion bt(const Eigen::Quaterniond& q) {
  return {q.x(), q.y(), q.z(), q.w()};
}
Eigen::Vector3d eig(const btVector3& v) {
  return {v.x(), v.y(), v.z()};
}
Eigen::Quaterniond eig(const btQuaternion& q) {
  return {q.w(), q.x(), q.y(), q.z()};
}
// A geom's shape in its own frame, a capsule along local axis `axis` (0 x, 1 y, 2 z: the geom's
// own axis is z; a link frame may carry it along another).
std::unique_ptr<btCollisionShape> geom_shape(const ColliderGeom& g, int axis) {
  if (g.type == morph::GeomType::Sphere) return std::make_unique<btSphereShape>(g.radius);
  const double h = 2 * g.half_length;
  if (axis == 0) return std::make_unique<btCapsuleShapeX>(g.radius, h);
  if (axis == 1) return std::make_unique<btCapsuleShape>(g.radius, h);
  return std::make_unique<btCapsuleShapeZ>(g.radius, h);
}

Eigen::Matrix3d rot_y(double a) {
  return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).matrix();
}

// MuJoCo 2.2's soft contact for one body's floor contacts (ContactSoftness). MuJoCo solves
// (A + R) f = a_ref - a0 over its contact rows, with A = J M^-1 J', a_ref = -B v - K imp (dist -
// margin), K and B from solref (timeconst at least 2 h: refsafe), imp the impedance (solimp, from
// the depth) and R = (1 - imp) / imp x w its regulariser, w from the body's invweight0. Its
// default pyramidal cone with condim 3 has four edge rows n +- mu t1, n +- mu t2 sharing one
// R_e = 2 mu^2 (1 + mu^2) w (1 - imp) / imp; for a planar robot (t2 idle: two edges along n)
// that is, in normal and tangent terms, R_n = R_e / 4 and R_t = R_e / (2 mu^2) with the same
// a_ref (K on the normal only). An Euler step makes it the impulse equation (A + R) p = -(v_pre -
// v) - h B v - h K imp (dist - margin), v the velocity at the start of the step and v_pre
// Bullet's before its solve: a row with inverse diagonal 1 / (A + R), cfm term R / (A + R).
struct SoftContact {
  double K = 0, B = 0;  // 1/s^2, 1/s
  std::array<double, 5> solimp{};
  double margin = 0;
  double wn = 0, wt = 0;  // R_n and R_t per (1 - imp) / imp

  SoftContact() = default;
  SoftContact(const ContactSoftness& c, double invweight, double mu, double h)
      : solimp(c.solimp), margin(c.margin) {
    for (int k : {0, 1, 3}) solimp[k] = std::clamp(solimp[k], 1e-4, 0.9999);
    solimp[2] = std::max(0.0, solimp[2]);
    solimp[4] = std::max(1.0, solimp[4]);
    const double dmax = solimp[1];
    if (c.timeconst > 0) {
      const double tc = std::max(c.timeconst, 2 * h);
      K = 1 / (dmax * dmax * tc * tc * c.dampratio * c.dampratio);
      B = 2 / (dmax * tc);
    } else {  // solref (-stiffness, -damping)
      K = -c.timeconst / (dmax * dmax);
      B = -c.dampratio / dmax;
    }
    if (mu > 0) {
      const double re = 2 * mu * mu * (1 + mu * mu) * invweight;
      wn = re / 4;
      wt = re / (2 * mu * mu);
    } else {
      wn = invweight;  // frictionless: one row, R = (1 - imp) / imp w
    }
  }
  // MuJoCo's impedance at `dist` (getimpedance, clamped to [1e-4, 0.9999]).
  double impedance(double dist) const {
    const double dmin = solimp[0], dmax = solimp[1], width = solimp[2], mid = solimp[3],
                 power = solimp[4];
    double imp = dmin;
    const double x = width > 0 ? std::abs((dist - margin) / width) : 1;
    if (x >= 1) {
      imp = dmax;
    } else if (x > 0) {
      double y = x;
      if (power != 1)
        y = x <= mid ? std::pow(x, power) / std::pow(mid, power - 1)
                     : 1 - std::pow(1 - x, power) / std::pow(1 - mid, power - 1);
      imp = dmin + y * (dmax - dmin);
    }
    return std::clamp(imp, 1e-4, 0.9999);
  }
};

// A hinge range as two unilateral rows, made speculative. Bullet's btMultiBodyJointLimitConstraint
// adds its rows only once the range is already violated and, with split impulses on, never
// pulls the joint back (the multibody solver drops the positional term): a fast joint overshoots
// by its velocity times the step and stays there. Here a row is added as soon as the joint can
// reach the bound within this step; it lets the joint arrive exactly at the bound. A violated
// joint may not go deeper and comes back at the pace of MuJoCo's reference acceleration (K, B and
// impedance of SoftContact from the joint's solreflimit and solimplimit): a hinge that starts
// outside its range, such as the humanoid's knees in their model pose, is eased back over about
// timeconst, not kicked back in a few steps.
class HingeLimit final : public btMultiBodyConstraint {
 public:
  // rad: rows exist before they are needed, so that an impulse from a contact solved in the
  // same step (which the velocity test below cannot foresee) meets the limit too.
  static constexpr double kMargin = 0.1;

  // any_collider: one of the robot's colliders, or null when it has none.
  // soft: the limit's softness; v_old: the velocity vector at the start of the step.
  HingeLimit(btMultiBody* body, int link, double lo, double hi,
             const btCollisionObject* any_collider, const SoftContact& soft,
             const std::vector<double>* v_old)
      : btMultiBodyConstraint(body, body, link, body->getLink(link).m_parent, 2, true,
                              MULTIBODY_CONSTRAINT_LIMIT),
        collider_(any_collider),
        lo_(lo),
        hi_(hi),
        soft_(soft),
        v_old_(v_old) {}

  void finalizeMultiDof() override {
    allocateJacobiansMultiDof();
    const int offset = 6 + m_bodyA->getLink(m_linkA).m_dofOffset;
    jacobianA(0)[offset] = 1;   // row 0: q - lo >= 0
    jacobianB(1)[offset] = -1;  // row 1: hi - q >= 0
    m_numDofsFinalized = m_jacSizeBoth;
  }
  int getIslandIdA() const override { return island(); }
  int getIslandIdB() const override { return island(); }
  void debugDraw(btIDebugDraw*) override {}

  void createConstraintRows(btMultiBodyConstraintArray& rows, btMultiBodyJacobianData& data,
                            const btContactSolverInfo& info) override {
    if (m_numDofsFinalized != m_jacSizeBoth) finalizeMultiDof();
    const double q = m_bodyA->getJointPos(m_linkA);
    const double qd = m_bodyA->getJointVel(m_linkA);
    const double h = info.m_timeStep;
    const btVector3 zero(0, 0, 0);
    for (int r = 0; r < 2; ++r) {
      const double dist = r == 0 ? q - lo_ : hi_ - q;
      const double rate = r == 0 ? qd : -qd;  // d(dist)/dt
      if (dist + h * std::min(rate, 0.0) > kMargin) continue;
      btMultiBodySolverConstraint& row = rows.expandNonInitializing();
      row.m_orgConstraint = this;
      row.m_orgDofIndex = r;
      row.m_multiBodyA = m_bodyA;
      row.m_multiBodyB = m_bodyB;
      const double rel_vel =
          fillMultiBodyConstraint(row, data, jacobianA(r), jacobianB(r), zero, zero, zero, zero, 0,
                                  info, 0, m_maxAppliedImpulse);
      const btVector3 axis =
          (r == 0 ? 1.0 : -1.0) *
          quatRotate(m_bodyA->getLink(m_linkA).m_cachedWorldTransform.getRotation(),
                     m_bodyA->getLink(m_linkA).m_axes[0].m_topVec);
      row.m_contactNormal1.setZero();
      row.m_contactNormal2.setZero();
      row.m_relpos1CrossNormal = axis;
      row.m_relpos2CrossNormal = -axis;
      row.m_rhsPenetration = 0;
      if (dist >= 0) {  // the row's rate after the solve must be at least -dist / h
        row.m_rhs = (-dist / h - rel_vel) * row.m_jacDiagABInv;
        continue;
      }
      // Past the bound: no deeper, and back at the pace of MuJoCo's reference acceleration,
      // a_ref = -B v - K imp dist (solreflimit, solimplimit), from the step's start velocity.
      const double imp = soft_.impedance(dist);
      const double rate_old =
          (r == 0 ? 1 : -1) * (*v_old_)[6 + m_bodyA->getLink(m_linkA).m_dofOffset];
      const double target =
          std::max(0.0, rate_old + h * (-soft_.B * rate_old - soft_.K * imp * dist));
      row.m_rhs = (target - rel_vel) * row.m_jacDiagABInv;
    }
  }

 private:
  // The whole robot is one island: any of its colliders names it.
  int island() const { return collider_ ? collider_->getIslandTag() : -1; }
  const btCollisionObject* collider_;
  double lo_, hi_;
  SoftContact soft_;
  const std::vector<double>* v_old_;
};

// The floor contacts of a planar robot, with one friction row per contact: the floor's tangent
// in the plane of motion. Bullet's multibody solver gives every contact two friction rows along
// a basis of the contact plane that ignores the motion (the multibody world turns
// SOLVER_USE_2_FRICTION_DIRECTIONS on for that) and clamps the pair to the friction cone. For a
// body that moves only in the x-z plane the out-of-plane row has a zero Jacobian (the solver
// disables it), yet it costs a Jacobian and an articulated-body response per contact and step.
// One row clamped to [-mu N, mu N] in every sweep is the cone of that pair with the idle row
// left out: the solve below is Bullet's sweep (limits, normals, friction, in its order) with
// that one change, so a step gives what Bullet's two rows give, bit for bit (the colliders have
// no rolling or spinning friction, and no contact row is warm-started in either). A robot with a
// hinge about another axis keeps Bullet's two rows (planar off).
class FloorContactSolver final : public btMultiBodyConstraintSolver {
 public:
  void set_planar(bool planar) { planar_ = planar; }
  bool planar() const { return planar_; }
  // MuJoCo's soft contacts, per link (empty: Bullet's hard ones); v_old: the multibody's velocity
  // vector at the start of the step, which World::step records.
  void set_soft(std::vector<SoftContact> per_link, const std::vector<double>* v_old) {
    soft_ = std::move(per_link);
    v_old_ = v_old;
  }

 protected:
  void convertContacts(btPersistentManifold** manifolds, int count,
                       const btContactSolverInfo& info) override {
    if (!planar_) {
      btMultiBodyConstraintSolver::convertContacts(manifolds, count, info);
      soften(info);
      return;
    }
    for (int i = 0; i < count; ++i) convert_manifold(*manifolds[i], info);
    soften(info);
    // The joint limits (and any other multibody constraint), not warm-started, as Bullet does
    // without SOLVER_USE_ARTICULATED_WARMSTARTING.
    m_data.m_solverBodyPool = &m_tmpSolverBodyPool;
    m_data.m_fixedBodyId = m_fixedBodyId;
    for (int i = 0; i < m_tmpNumMultiBodyConstraints; ++i)
      m_tmpMultiBodyConstraints[i]->createConstraintRows(m_multiBodyNonContactConstraints, m_data,
                                                         info);
    for (int i = 0; i < m_multiBodyNonContactConstraints.size(); ++i)
      m_multiBodyNonContactConstraints[i].m_appliedImpulse = 0;
  }

 private:
  // The row's Jacobian dotted with a velocity vector (the multibody's layout, base included).
  btScalar row_dot(const btMultiBodySolverConstraint& row, const btScalar* vA,
                   const btScalar* vB) const {
    btScalar r = 0;
    if (row.m_multiBodyA) {
      const btScalar* j = &m_data.m_jacobians[row.m_jacAindex];
      for (int i = 0; i < row.m_multiBodyA->getNumDofs() + 6; ++i) r += j[i] * vA[i];
    }
    if (row.m_multiBodyB) {
      const btScalar* j = &m_data.m_jacobians[row.m_jacBindex];
      for (int i = 0; i < row.m_multiBodyB->getNumDofs() + 6; ++i) r += j[i] * vB[i];
    }
    return r;
  }
  int robot_link(const btMultiBodySolverConstraint& row) const {
    return row.m_multiBodyA ? row.m_linkA : row.m_multiBodyB ? row.m_linkB : -1;
  }
  // One row made soft: regulariser R from the impedance and the row's weight w, target the
  // velocity at the start of the step damped by B and pulled back by stiffness K over depth d
  // (K = 0 for friction rows). One expression for both kinds, so that they round alike.
  void soften_row(btMultiBodySolverConstraint& row, double imp, double w, double h, double B,
                  double K, double d) const {
    const btScalar* v_pre =
        (row.m_multiBodyA ? row.m_multiBodyA : row.m_multiBodyB)->getVelocityVector();
    const double A = 1 / row.m_jacDiagABInv;
    const double R = std::max(1e-15, (1 - imp) / imp * w);
    const double inv = 1 / (A + R);
    const double vp = row_dot(row, v_pre, v_pre), vo = row_dot(row, v_old_->data(), v_old_->data());
    row.m_jacDiagABInv = inv;
    row.m_cfm = R * inv;
    row.m_rhs = (-vp + (1 - h * B) * vo - h * K * imp * d) * inv;
  }
  // Bullet's hard contact rows made MuJoCo's soft ones (SoftContact), the same pass on both
  // paths so that they stay equal bit for bit. A row Bullet disabled (no Jacobian: the idle
  // friction row) stays so; a point farther than the margin exerts nothing, as in MuJoCo.
  void soften(const btContactSolverInfo& info) {
    if (soft_.empty()) return;
    const double h = info.m_timeStep;
    imp_.resize(m_multiBodyNormalContactConstraints.size());
    for (int i = 0; i < m_multiBodyNormalContactConstraints.size(); ++i) {
      btMultiBodySolverConstraint& row = m_multiBodyNormalContactConstraints[i];
      const int link = robot_link(row);
      imp_[i] = -1;
      if (link < 0 || row.m_jacDiagABInv == 0) continue;
      const SoftContact& sc = soft_[link];
      const double dist =
          row.m_originalContactPoint
              ? static_cast<btManifoldPoint*>(row.m_originalContactPoint)->getDistance()
              : 0;
      if (dist >= sc.margin) {
        row.m_jacDiagABInv = 0;
        row.m_rhs = 0;
        row.m_cfm = 0;
        imp_[i] = 0;
        continue;
      }
      const double imp = sc.impedance(dist);
      imp_[i] = imp;
      soften_row(row, imp, sc.wn, h, sc.B, sc.K, dist - sc.margin);
    }
    for (int i = 0; i < m_multiBodyFrictionContactConstraints.size(); ++i) {
      btMultiBodySolverConstraint& row = m_multiBodyFrictionContactConstraints[i];
      const int link = robot_link(row);
      if (link < 0 || row.m_jacDiagABInv == 0) continue;
      const double imp = imp_[row.m_frictionIndex];
      if (imp < 0) continue;
      if (imp == 0) {
        row.m_jacDiagABInv = 0;
        row.m_rhs = 0;
        row.m_cfm = 0;
        continue;
      }
      const SoftContact& sc = soft_[link];
      soften_row(row, imp, sc.wt, h, sc.B, 0, 0);
    }
  }

  void convert_manifold(btPersistentManifold& manifold, const btContactSolverInfo& info) {
    const btMultiBodyLinkCollider* fcA = btMultiBodyLinkCollider::upcast(manifold.getBody0());
    const btMultiBodyLinkCollider* fcB = btMultiBodyLinkCollider::upcast(manifold.getBody1());
    btMultiBody* mbA = fcA ? fcA->m_multiBody : nullptr;
    btMultiBody* mbB = fcB ? fcB->m_multiBody : nullptr;
    auto* objA = const_cast<btCollisionObject*>(manifold.getBody0());
    auto* objB = const_cast<btCollisionObject*>(manifold.getBody1());
    const int bodyA = mbA ? -1 : getOrInitSolverBody(*objA, info.m_timeStep);
    const int bodyB = mbB ? -1 : getOrInitSolverBody(*objB, info.m_timeStep);
    for (int j = 0; j < manifold.getNumContacts(); ++j) {
      btManifoldPoint& cp = manifold.getContactPoint(j);
      if (cp.getDistance() > manifold.getContactProcessingThreshold()) {
        cp.m_appliedImpulse = 0;  // no stale warm start once the point is back in range
        cp.m_prevRHS = 0;
        continue;
      }
      const int normal_index = m_multiBodyNormalContactConstraints.size();
      btMultiBodySolverConstraint& row =
          m_multiBodyNormalContactConstraints.expandNonInitializing();
      row.m_orgConstraint = nullptr;
      row.m_orgDofIndex = -1;
      row.m_solverBodyIdA = bodyA;
      row.m_solverBodyIdB = bodyB;
      row.m_multiBodyA = mbA;
      if (mbA) row.m_linkA = fcA->m_link;
      row.m_multiBodyB = mbB;
      if (mbB) row.m_linkB = fcB->m_link;
      row.m_originalContactPoint = &cp;
      btScalar relaxation = 1;
      setupMultiBodyContactConstraint(row, cp.m_normalWorldOnB, cp.m_appliedImpulse, cp, info,
                                      relaxation, false);
      row.m_frictionIndex = m_multiBodyFrictionContactConstraints.size();
      cp.m_lateralFrictionDir1 = cp.m_normalWorldOnB.cross(kJointAxis).normalized();
      cp.m_lateralFrictionDir2 = kJointAxis;
      addMultiBodyFrictionConstraint(cp.m_lateralFrictionDir1, cp.m_appliedImpulseLateral1,
                                     &manifold, normal_index, cp, objA, objB, relaxation, info);
    }
  }

  btScalar solveSingleIteration(int iteration, btCollisionObject** bodies, int num_bodies,
                                btPersistentManifold** manifolds, int num_manifolds,
                                btTypedConstraint** constraints, int num_constraints,
                                const btContactSolverInfo& info, btIDebugDraw* draw) override {
    if (!planar_)
      return btMultiBodyConstraintSolver::solveSingleIteration(
          iteration, bodies, num_bodies, manifolds, num_manifolds, constraints, num_constraints,
          info, draw);
    // Rigid bodies (none here) as Bullet solves them; then the multibody rows.
    btScalar residual = btSequentialImpulseConstraintSolver::solveSingleIteration(
        iteration, bodies, num_bodies, manifolds, num_manifolds, constraints, num_constraints, info,
        draw);
    const auto solve = [&](btMultiBodySolverConstraint& row) {
      const btScalar r = resolveSingleConstraintRowGeneric(row);
      residual = std::max(residual, r * r);
      if (row.m_multiBodyA) row.m_multiBodyA->setPosUpdated(false);
      if (row.m_multiBodyB) row.m_multiBodyB->setPosUpdated(false);
    };
    // Limits, info.m_numNonContactInnerIterations times per sweep (and the
    // residual of the last inner sweep), as Bullet's sweep does.
    const int n_limits = m_multiBodyNonContactConstraints.size();
    btScalar non_contact = 0;
    for (int k = 0; k < info.m_numNonContactInnerIterations; ++k) {
      non_contact = 0;
      for (int j = 0; j < n_limits; ++j) {
        btMultiBodySolverConstraint& row =
            m_multiBodyNonContactConstraints[iteration & 1 ? j : n_limits - 1 - j];
        const btScalar r = resolveSingleConstraintRowGeneric(row);
        non_contact = std::max(non_contact, r * r);
        if (row.m_multiBodyA) row.m_multiBodyA->setPosUpdated(false);
        if (row.m_multiBodyB) row.m_multiBodyB->setPosUpdated(false);
      }
    }
    residual = std::max(residual, non_contact);
    if (iteration >= info.m_numIterations) return residual;  // extra sweeps: limits only
    for (int j = 0; j < m_multiBodyNormalContactConstraints.size(); ++j)
      solve(m_multiBodyNormalContactConstraints[j]);
    for (int j = 0; j < m_multiBodyFrictionContactConstraints.size(); ++j) {
      btMultiBodySolverConstraint& row = m_multiBodyFrictionContactConstraints[j];
      const btScalar normal =
          m_multiBodyNormalContactConstraints[row.m_frictionIndex].m_appliedImpulse;
      row.m_lowerLimit = -row.m_friction * normal;
      row.m_upperLimit = row.m_friction * normal;
      solve(row);
    }
    return residual;
  }

  bool planar_ = false;
  std::vector<SoftContact> soft_;
  const std::vector<double>* v_old_ = nullptr;
  std::vector<double> imp_;  // per normal row: its impedance; 0 out of range, -1 hard
  inline static const btVector3 kJointAxis{0, 1, 0};  // world: every hinge's, when planar
};

// One internal step without stepSimulation's bookkeeping for rigid bodies, motion states and
// interpolation (this world has none): gravity, the step, cleared forces.
class MultiBodyWorld final : public btMultiBodyDynamicsWorld {
 public:
  using btMultiBodyDynamicsWorld::btMultiBodyDynamicsWorld;
  void single_step(double h) {
    applyGravity();
    internalSingleStepSimulation(h);
    clearForces();
  }
  // Set: the floor contacts found directly instead of by Bullet's broadphase and dispatch.
  FloorContacts* floor_contacts = nullptr;
  // The robot's colliders as its one simulation island, tagged once (see solveConstraints).
  void set_one_island(std::vector<btCollisionObject*> colliders) {
    island_ = std::move(colliders);
    for (btCollisionObject* c : island_) c->setIslandTag(kIsland);
  }

 protected:
  void performDiscreteCollisionDetection() override {
    if (floor_contacts)
      floor_contacts->update();
    else
      btMultiBodyDynamicsWorld::performDiscreteCollisionDetection();
  }
  // The predicted transforms serve continuous collision of rigid bodies; this world has none,
  // and discrete collision reads the current transforms.
  void predictUnconstraintMotion(btScalar) override {}

  // One robot on a static floor is one island, its colliders and joint limits, every step: the
  // union-find and the island sort that Bullet runs per step to find that are skipped, and the
  // island goes to Bullet's island callback as its island pass would hand it over. The contact
  // manifolds are put in the order Bullet's quicksort by island leaves them (all keys equal, so
  // a fixed permutation), which the solver's row order, and with it every bit, depends on.
  void calculateSimulationIslands() override {
    if (island_.empty()) btMultiBodyDynamicsWorld::calculateSimulationIslands();
  }
  void solveConstraints(btContactSolverInfo& info) override {
    if (island_.empty()) {
      btMultiBodyDynamicsWorld::solveConstraints(info);
      return;
    }
    solveExternalForces(info);
    btDispatcher& dispatcher = *getDispatcher();
    manifolds_.resize(0);
    for (int i = 0; i < dispatcher.getNumManifolds(); ++i)
      manifolds_.push_back(dispatcher.getManifoldByIndexInternal(i));
    manifolds_.quickSort(ByIsland());
    m_solverMultiBodyIslandCallback->processIsland(island_.data(), static_cast<int>(island_.size()),
                                                   manifolds_.size() ? &manifolds_[0] : nullptr,
                                                   manifolds_.size(), kIsland);
    solveInternalConstraints(info);
  }

 private:
  static constexpr int kIsland = 0;
  struct ByIsland {  // Bullet's manifold order: by the island of the first non-static body
    static int island(const btPersistentManifold* m) {
      const int tag = m->getBody0()->getIslandTag();
      return tag >= 0 ? tag : m->getBody1()->getIslandTag();
    }
    bool operator()(const btPersistentManifold* a, const btPersistentManifold* b) const {
      return island(a) < island(b);
    }
  };
  std::vector<btCollisionObject*> island_;
  btAlignedObjectArray<btPersistentManifold*> manifolds_;
};

}  // namespace

struct World::Bullet {
  btDefaultCollisionConfiguration config;
  btCollisionDispatcher dispatcher{&config};
  btSimpleBroadphase broadphase;
  FloorContactSolver solver;
  MultiBodyWorld world{&dispatcher, &broadphase, &solver, &config};

  btStaticPlaneShape floor_shape{btVector3(0, 0, 1), 0};
  btCollisionObject floor;
  std::vector<std::unique_ptr<btCollisionShape>> shapes;
  std::vector<std::unique_ptr<btCompoundShape>> compounds;
  std::unique_ptr<btMultiBody> body;
  std::vector<std::unique_ptr<btMultiBodyLinkCollider>> colliders;
  std::vector<std::unique_ptr<HingeLimit>> limits;
  std::unique_ptr<FloorContacts> contacts;  // when found directly; released before the dispatcher

  // Root mapping between MuJoCo's (x, z, angle) and Bullet's planar (angle, t1, t2).
  Eigen::Vector3d r0;      // root anchor -> root COM, world, model pose
  btVector3 base_pos;      // the fixed base (world), restored with every state
  Eigen::Vector3d B1, B2;  // planar translation axes in world
  // Per body: the body frame origin in the link (COM principal) frame.
  std::vector<btVector3> origin_in_link;
  std::vector<btQuaternion> link_to_body;  // conj(principal)
  // Damping after the implicit correction, per dof (nq): d / (1 + h d / I).
  std::vector<double> damping_eff;

  // Scratch, sized once.
  btAlignedObjectArray<btQuaternion> world_to_local;
  btAlignedObjectArray<btVector3> local_origin;
  std::vector<btVector3> omega, vel;
  std::vector<double> v_old;  // the velocity vector at the start of a step (soft contacts)

  ~Bullet() {
    for (auto& c : limits) world.removeMultiBodyConstraint(c.get());
    for (auto& c : colliders) world.removeCollisionObject(c.get());
    if (body) world.removeMultiBody(body.get());
    world.removeCollisionObject(&floor);
  }

  // The stages of World::World, in order.
  void add_floor(const Model& m);
  void choose_contact_rows(const Model& m, const ModelPose& pose, bool bullet_pipeline);
  void build_body(const Model& m, const ModelPose& pose);
  void add_colliders(const Model& m);
  void find_contacts_directly();
  void add_hinge_limits(const Model& m);
  void size_state(const Model& m);
  void soften_contacts(const Model& m);
};

// MuJoCo's soft floor contacts from each body's solref, solimp and margin (SoftContact).
void World::Bullet::soften_contacts(const Model& m) {
  v_old.assign(6 + body->getNumDofs(), 0.0);
  std::vector<SoftContact> per_link;
  for (int i = 0; i < m.nbody; ++i) {
    double mu = 0;
    for (const ColliderGeom& g : m.geoms[i]) mu = std::max(mu, g.friction);
    per_link.emplace_back(m.contact[i], m.invweight[i], mu, m.rules.timestep);
  }
  solver.set_soft(std::move(per_link), &v_old);
}

// Gravity, solver iterations and the floor plane.
void World::Bullet::add_floor(const Model& m) {
  world.setGravity(bt(m.gravity));
  world.getSolverInfo().m_numIterations = m.rules.solver_iterations;
  floor.setCollisionShape(&floor_shape);
  // Bullet multiplies the two friction coefficients: the robot's colliders carry the combined
  // value, so the floor's is 1.
  floor.setFriction(1);
  floor.setRestitution(0);
  world.addCollisionObject(&floor, kFloorGroup, kRobotGroup);
}

// Every hinge about world y (the root's always is): contacts need one friction row.
void World::Bullet::choose_contact_rows(const Model& m, const ModelPose& pose,
                                        bool bullet_pipeline) {
  bool planar = !bullet_pipeline;
  for (int i = 0; i < m.nbody; ++i)
    planar = planar && std::abs(std::abs((pose.quat[i] * m.joint_axis[i]).y()) - 1) < 1e-12;
  solver.set_planar(planar);
  if (planar) world.getSolverInfo().m_solverMode &= ~SOLVER_USE_2_FRICTION_DIRECTIONS;
}

// The multibody: link 0 the planar root about the torso COM on a base fixed at that COM's model
// pose, link i > 0 body i's hinge.
void World::Bullet::build_body(const Model& m, const ModelPose& pose) {
  const int nb = m.nbody;
  const std::vector<Eigen::Quaterniond>& wq = pose.quat;
  body = std::make_unique<btMultiBody>(nb, 0.0, btVector3(0, 0, 0), true, false);
  btMultiBody& mb = *body;
  const LinkFrame& root = m.link[0];
  const Eigen::Quaterniond root_link_q = wq[0] * root.principal;
  const Eigen::Vector3d root_com = pose.pos[0] + wq[0] * root.com;
  base_pos = bt(root_com);
  mb.setBasePos(base_pos);
  mb.setWorldToBaseRot(btQuaternion(0, 0, 0, 1));
  const btQuaternion Z = bt(root_link_q.conjugate());
  const btVector3 n_this = quatRotate(Z, btVector3(0, 1, 0));
  mb.setupPlanar(0, root.mass, bt(root.inertia), -1, Z, n_this, btVector3(0, 0, 0), true);
  r0 = wq[0] * (root.com - m.joint_anchor[0]);
  B1 = eig(quatRotate(Z.inverse(), mb.getLink(0).getAxisBottom(1)));
  B2 = eig(quatRotate(Z.inverse(), mb.getLink(0).getAxisBottom(2)));

  for (int i = 1; i < nb; ++i) {
    const int p = m.parent[i];
    const LinkFrame& lf = m.link[i];
    const LinkFrame& pf = m.link[p];
    // This link's orientation relative to the parent link's, both in principal frames.
    const Eigen::Quaterniond rel = pf.principal.conjugate() * m.body_quat[i] * lf.principal;
    const Eigen::Vector3d anchor_in_parent = m.body_pos[i] + m.body_quat[i] * m.joint_anchor[i];
    const Eigen::Vector3d pivot_from_parent_com =
        pf.principal.conjugate() * (anchor_in_parent - pf.com);
    const Eigen::Vector3d com_from_pivot = lf.principal.conjugate() * (lf.com - m.joint_anchor[i]);
    const Eigen::Vector3d axis = lf.principal.conjugate() * m.joint_axis[i];
    mb.setupRevolute(i, lf.mass, bt(lf.inertia), p, bt(rel.conjugate()), bt(axis),
                     bt(pivot_from_parent_com), bt(com_from_pivot), true);
  }
  mb.finalizeMultiDof();
  mb.setLinearDamping(0);
  mb.setAngularDamping(0);
  mb.setMaxCoordinateVelocity(1e9);
  // Every joint turns about world y, so omega x I omega vanishes exactly when world y is a
  // principal axis of every link; Bullet then need not compute it.
  bool y_principal = true;
  for (int i = 0; i < nb; ++i) {
    const Eigen::Vector3d y = (wq[i] * m.link[i].principal).conjugate() * Eigen::Vector3d::UnitY();
    const Eigen::Vector3d Iy = m.link[i].inertia.cwiseProduct(y);
    y_principal =
        y_principal && (Iy - y.dot(Iy) * y).norm() <= 1e-12 * (1 + m.link[i].inertia.sum());
  }
  mb.setUseGyroTerm(!y_principal);
  mb.setHasSelfCollision(false);
  mb.setCanSleep(false);
  world.addMultiBody(&mb, kRobotGroup, kFloorGroup);

  origin_in_link.resize(nb);
  link_to_body.resize(nb);
  for (int i = 0; i < nb; ++i) {
    const Eigen::Quaterniond inv = m.link[i].principal.conjugate();
    origin_in_link[i] = bt(Eigen::Vector3d(inv * (-m.link[i].com)));
    link_to_body[i] = bt(inv);
  }
}

// Colliders, floor contacts only: per body, its geom itself when it sits at the link frame's
// origin along one of its axes (one geom of uniform density always does: the COM frame is the
// geom's own), otherwise a compound of its geoms in the link frame. Bullet's compound path costs
// a child dispatch per contact query; the result is the same shape.
void World::Bullet::add_colliders(const Model& m) {
  const int nb = m.nbody;
  btMultiBody& mb = *body;
  world_to_local.resize(nb + 1);
  local_origin.resize(nb + 1);
  mb.forwardKinematics(world_to_local, local_origin);
  for (int i = 0; i < nb; ++i) {
    if (m.geoms[i].empty()) continue;
    const Eigen::Quaterniond inv = m.link[i].principal.conjugate();
    double friction = 0;
    for (const ColliderGeom& g : m.geoms[i]) friction = std::max(friction, g.friction);
    btCollisionShape* shape = nullptr;
    if (m.geoms[i].size() == 1) {
      const ColliderGeom& g = m.geoms[i][0];
      const Eigen::Vector3d offset = inv * (g.pos - m.link[i].com);
      const Eigen::Vector3d axis = (inv * g.quat) * Eigen::Vector3d::UnitZ();
      int along = -1;
      for (int k = 0; k < 3; ++k)
        if (std::abs(std::abs(axis[k]) - 1) < 1e-12) along = k;
      if (offset.norm() < 1e-12 * (1 + g.radius) &&
          (g.type == morph::GeomType::Sphere || along >= 0)) {
        shapes.push_back(geom_shape(g, along));
        shape = shapes.back().get();
      }
    }
    if (!shape) {
      auto compound = std::make_unique<btCompoundShape>(false, static_cast<int>(m.geoms[i].size()));
      for (const ColliderGeom& g : m.geoms[i]) {
        btTransform local(bt(Eigen::Quaterniond(inv * g.quat)),
                          bt(Eigen::Vector3d(inv * (g.pos - m.link[i].com))));
        shapes.push_back(geom_shape(g, 2));
        compound->addChildShape(local, shapes.back().get());
      }
      shape = compound.get();
      compounds.push_back(std::move(compound));
    }
    // Bullet has one friction per collider: the body's largest (they agree in practice).
    auto col = std::make_unique<btMultiBodyLinkCollider>(&mb, i);
    col->setCollisionShape(shape);
    col->setWorldTransform(mb.getLink(i).m_cachedWorldTransform);
    col->setFriction(friction);
    col->setRestitution(0);
    col->setActivationState(DISABLE_DEACTIVATION);
    world.addCollisionObject(col.get(), kRobotGroup, kFloorGroup);
    mb.getLink(i).m_collider = col.get();
    colliders.push_back(std::move(col));
  }
}

// Floor contacts found directly, in one island (WorldOptions::bullet_pipeline false).
void World::Bullet::find_contacts_directly() {
  contacts = std::make_unique<FloorContacts>(dispatcher, floor, floor_shape);
  for (const auto& c : colliders) contacts->add(*c);
  world.floor_contacts = contacts.get();
  // Without a collider there is no island for Bullet to solve the limits in; keep its way.
  std::vector<btCollisionObject*> island;
  for (const auto& c : colliders) island.push_back(c.get());
  world.set_one_island(std::move(island));
}

// One constraint per limited hinge.
void World::Bullet::add_hinge_limits(const Model& m) {
  btMultiBody& mb = *body;
  for (int i = 1; i < m.nbody; ++i) {
    const int d = link_dof(i);
    if (!m.limited[d]) continue;
    // MuJoCo's limit reference (K, B, impedance); its regulariser is not used (a hard row).
    const SoftContact soft(m.limit_softness[d], m.dof_invweight[d], 0, m.rules.timestep);
    auto c = std::make_unique<HingeLimit>(
        &mb, i, m.range_lo[d] - m.qpos0[d], m.range_hi[d] - m.qpos0[d],
        colliders.empty() ? nullptr : colliders[0].get(), soft, &v_old);
    c->setMaxAppliedImpulse(1e6);
    world.addMultiBodyConstraint(c.get());
    limits.push_back(std::move(c));
  }
}

// The implicitly corrected damping per dof, d / (1 + h d / I), and the scratch of a step.
void World::Bullet::size_state(const Model& m) {
  const double h = m.rules.timestep;
  damping_eff.resize(m.nq);
  for (int d = 0; d < m.nq; ++d) {
    const double I = m.dof_inertia[d];
    damping_eff[d] = I > 0 ? m.damping[d] / (1 + h * m.damping[d] / I) : m.damping[d];
  }
  omega.resize(m.nbody + 1);
  vel.resize(m.nbody + 1);
}

World::World(const Model& model, WorldOptions options)
    : model_(model), bt_(std::make_unique<Bullet>()) {
  Bullet& b = *bt_;
  const Model& m = model_;
  const ModelPose pose = model_pose(m);
  b.add_floor(m);
  b.choose_contact_rows(m, pose, options.bullet_pipeline);
  b.build_body(m, pose);
  b.add_colliders(m);
  if (!options.bullet_pipeline) b.find_contacts_directly();
  b.soften_contacts(m);
  b.add_hinge_limits(m);
  b.size_state(m);
  std::vector<double> qvel(m.nq, 0.0);
  set_state(m.qpos0, qvel);
}

World::~World() = default;

void World::set_state(std::span<const double> q, std::span<const double> qdot) {
  const Model& m = model_;
  if (q.size() != static_cast<size_t>(m.nq) || qdot.size() != static_cast<size_t>(m.nq))
    throw std::invalid_argument("World::set_state: expected " + std::to_string(m.nq) + " values");
  Bullet& b = *bt_;
  btMultiBody& mb = *b.body;
  const double s = m.root_axis_sign;
  const double th = s * (q[2] - m.qpos0[2]);
  const double thd = s * qdot[2];
  const Eigen::Matrix3d R = rot_y(th);
  const Eigen::Vector3d t = Eigen::Vector3d(q[0] - m.qpos0[0], 0, q[1] - m.qpos0[1]) +
                            (R - Eigen::Matrix3d::Identity()) * b.r0;
  const Eigen::Vector3d td =
      Eigen::Vector3d(qdot[0], 0, qdot[1]) + thd * Eigen::Vector3d::UnitY().cross(R * b.r0);
  const Eigen::Vector3d tl = R.transpose() * td;
  const double rp[3] = {th, b.B1.dot(t), b.B2.dot(t)};
  const double rv[3] = {thd, b.B1.dot(tl), b.B2.dot(tl)};
  // A non-finite step can leave NaN in the fixed base too (0 x inf): restore it as well.
  mb.setBasePos(b.base_pos);
  mb.setWorldToBaseRot(btQuaternion(0, 0, 0, 1));
  mb.setBaseVel(btVector3(0, 0, 0));
  mb.setBaseOmega(btVector3(0, 0, 0));
  mb.setJointPosMultiDof(0, rp);
  mb.setJointVelMultiDof(0, rv);
  for (int i = 1; i < m.nbody; ++i) {
    const int d = link_dof(i);
    mb.setJointPos(i, q[d] - m.qpos0[d]);
    mb.setJointVel(i, qdot[d]);
  }
  mb.clearForcesAndTorques();
  mb.clearConstraintForces();
  mb.forwardKinematics(b.world_to_local, b.local_origin);
  mb.updateCollisionObjectWorldTransforms(b.world_to_local, b.local_origin);
  // Contact points from the previous state would persist into the new one.
  if (b.contacts) {
    b.contacts->clear();
    return;
  }
  btOverlappingPairCache* pairs = b.world.getBroadphase()->getOverlappingPairCache();
  for (auto& c : b.colliders) {
    if (c->getBroadphaseHandle())
      pairs->cleanProxyFromPairs(c->getBroadphaseHandle(), &b.dispatcher);
  }
  b.world.updateAabbs();
}

void World::get_state(std::span<double> q, std::span<double> qdot) const {
  const Model& m = model_;
  if (q.size() != static_cast<size_t>(m.nq) || qdot.size() != static_cast<size_t>(m.nq))
    throw std::invalid_argument("World::get_state: expected " + std::to_string(m.nq) + " values");
  const Bullet& b = *bt_;
  const btMultiBody& mb = *b.body;
  const double* rp = mb.getJointPosMultiDof(0);
  const double* rv = mb.getJointVelMultiDof(0);
  const double th = rp[0], thd = rv[0];
  const Eigen::Matrix3d R = rot_y(th);
  const Eigen::Vector3d t = rp[1] * b.B1 + rp[2] * b.B2;
  const Eigen::Vector3d d = t - (R - Eigen::Matrix3d::Identity()) * b.r0;
  const Eigen::Vector3d td = R * (rv[1] * b.B1 + rv[2] * b.B2);
  const Eigen::Vector3d dd = td - thd * Eigen::Vector3d::UnitY().cross(R * b.r0);
  const double s = m.root_axis_sign;
  q[0] = m.qpos0[0] + d.x();
  q[1] = m.qpos0[1] + d.z();
  q[2] = m.qpos0[2] + s * th;
  qdot[0] = dd.x();
  qdot[1] = dd.z();
  qdot[2] = s * thd;
  for (int i = 1; i < m.nbody; ++i) {
    const int d = link_dof(i);
    q[d] = m.qpos0[d] + mb.getJointPos(i);
    qdot[d] = mb.getJointVel(i);
  }
}

bool World::step(std::span<const double> ctrl) {
  const Model& m = model_;
  Bullet& b = *bt_;
  btMultiBody& mb = *b.body;
  // Passive forces (MuJoCo: spring to qpos 0, viscous damper) on the hinges; Bullet clears joint
  // torques after every internal step, so they are set anew each call.
  for (int i = 1; i < m.nbody; ++i) {
    const int d = link_dof(i);
    const double q = mb.getJointPos(i) + m.qpos0[d];
    const double qd = mb.getJointVel(i);
    mb.addJointTorque(i, -m.stiffness[d] * q - b.damping_eff[d] * qd);
  }
  for (int u = 0; u < m.nu; ++u) mb.addJointTorque(dof_link(m.motor_dof[u]), m.gear[u] * ctrl[u]);
  std::copy_n(mb.getVelocityVector(), b.v_old.size(), b.v_old.begin());
  b.world.single_step(m.rules.timestep);

  bool finite = true;
  for (int k = 0; k < 3; ++k)
    finite = finite && std::isfinite(mb.getJointPosMultiDof(0)[k]) &&
             std::isfinite(mb.getJointVelMultiDof(0)[k]);
  for (int i = 1; i < m.nbody; ++i)
    finite = finite && std::isfinite(mb.getJointPos(i)) && std::isfinite(mb.getJointVel(i));
  return finite;
}

void World::kinematics(std::vector<BodyKinematics>& out) {
  const Model& m = model_;
  Bullet& b = *bt_;
  btMultiBody& mb = *b.body;
  mb.forwardKinematics(b.world_to_local, b.local_origin);
  mb.compTreeLinkVelocities(b.omega.data(), b.vel.data());
  out.resize(m.nbody);
  for (int i = 0; i < m.nbody; ++i) {
    const btQuaternion link_q = b.world_to_local[i + 1].inverse();
    const btVector3& com = b.local_origin[i + 1];
    const btVector3& w = b.omega[i + 1];
    const btVector3 v = b.vel[i + 1] + w.cross(b.origin_in_link[i]);
    BodyKinematics& k = out[i];
    k.pos = eig(com + quatRotate(link_q, b.origin_in_link[i]));
    k.linvel = eig(quatRotate(link_q, v));
    k.angvel = eig(quatRotate(link_q, w));
    k.quat = eig(link_q * b.link_to_body[i]).normalized();
  }
}

bool World::planar_friction() const {
  return bt_->solver.planar();
}

int World::num_contacts() const {
  const Bullet& b = *bt_;
  int n = 0;
  const int manifolds = b.dispatcher.getNumManifolds();
  for (int i = 0; i < manifolds; ++i) {
    const btPersistentManifold* pm = b.dispatcher.getManifoldByIndexInternal(i);
    for (int c = 0; c < pm->getNumContacts(); ++c)
      if (pm->getContactPoint(c).getDistance() <= 0) ++n;
  }
  return n;
}

}  // namespace anymorph::sim
