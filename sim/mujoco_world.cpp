#include "sim/mujoco_world.h"

#include <mujoco/mujoco.h>

#include <cmath>
#include <cstring>
#include <mutex>
#include <stdexcept>
#include <string>

#include "morphologies/mjcf.h"

namespace anymorph::sim {

namespace {

// MuJoCo's default error handler exits the process and its warning handler writes a log file
// into the working directory; errors become exceptions instead, and warnings are read from
// mjData's counters (step() checks them), so the hooks are set once per process.
void install_mujoco_handlers() {
  static std::once_flag once;
  std::call_once(once, [] {
    mju_user_error = [](const char* msg) {
      throw std::runtime_error(std::string("MuJoCo: ") + msg);
    };
    mju_user_warning = [](const char*) {};
  });
}

struct ModelDeleter {
  void operator()(mjModel* m) const { mj_deleteModel(m); }
};
struct DataDeleter {
  void operator()(mjData* d) const { mj_deleteData(d); }
};

// Loads MJCF text through MuJoCo's in-memory file system.
mjModel* load_from_text(const std::string& xml, const std::string& name) {
  auto vfs = std::make_unique<mjVFS>();
  mj_defaultVFS(vfs.get());
  const std::string file = "model.xml";
  if (mj_makeEmptyFileVFS(vfs.get(), file.c_str(), static_cast<int>(xml.size())) != 0)
    throw std::runtime_error("morphology '" + name + "': MuJoCo's file system refused the MJCF");
  const int i = mj_findFileVFS(vfs.get(), file.c_str());
  std::memcpy(vfs->filedata[i], xml.data(), xml.size());
  char err[1000] = "";
  mjModel* m = mj_loadXML(file.c_str(), vfs.get(), err, sizeof err);
  mj_deleteVFS(vfs.get());
  if (!m) throw std::invalid_argument("morphology '" + name + "': MuJoCo refused it: " + err);
  return m;
}

int bad_state_warnings(const mjData* d) {
  return d->warning[mjWARN_BADQPOS].number + d->warning[mjWARN_BADQVEL].number +
         d->warning[mjWARN_BADQACC].number;
}

}  // namespace

struct MujocoWorld::Mj {
  std::unique_ptr<mjModel, ModelDeleter> m;
  std::unique_ptr<mjData, DataDeleter> d;
  std::vector<int> qadr;      // (nq) our coordinate -> MuJoCo qpos (= qvel: 1-dof joints only)
  std::vector<int> actuator;  // (nu) our motor -> MuJoCo actuator
};

MujocoWorld::MujocoWorld(const Model& model, const morph::Morphology& morph)
    : model_(model), mj_(std::make_unique<Mj>()) {
  install_mujoco_handlers();
  const std::string& name = model.name;
  mj_->m.reset(load_from_text(morph::write_mjcf(morph), name));
  mjModel* m = mj_->m.get();
  mj_->d.reset(mj_makeData(m));
  mjData* d = mj_->d.get();
  const auto mismatch = [&](const std::string& what) {
    return std::invalid_argument("morphology '" + name + "': MuJoCo's model has " + what);
  };
  if (m->nbody != model.nbody + 1)
    throw mismatch(std::to_string(m->nbody - 1) + " bodies, ours " + std::to_string(model.nbody));
  if (m->nq != model.nq || m->nv != model.nq || m->njnt != model.nq)
    throw mismatch(std::to_string(m->nq) + " coordinates, ours " + std::to_string(model.nq));
  if (m->nu != model.nu)
    throw mismatch(std::to_string(m->nu) + " motors, ours " + std::to_string(model.nu));
  // The rules' timestep drives both engines (custom robots keep their file's).
  m->opt.timestep = model.rules.timestep;

  // Bodies are written in our pre-order, so MuJoCo body b + 1 is our body b; a non-root body's
  // one hinge is our coordinate link_dof(b), the root's joints are told apart by type and axis.
  mj_resetData(m, d);
  mj_forward(m, d);
  mj_->qadr.assign(model.nq, -1);
  for (int j = 0; j < m->njnt; ++j) {
    const int b = m->jnt_bodyid[j] - 1;
    int dof = -1;
    if (b > 0) {
      dof = link_dof(b);
    } else if (b == 0 && m->jnt_type[j] == mjJNT_SLIDE) {
      const mjtNum* axis = d->xaxis + 3 * j;
      dof = std::abs(axis[0]) > 0.9 ? 0 : std::abs(axis[2]) > 0.9 ? 1 : -1;
    } else if (b == 0 && m->jnt_type[j] == mjJNT_HINGE) {
      dof = 2;
    }
    if (dof < 0 || mj_->qadr[dof] >= 0) {
      const char* joint = mj_id2name(m, mjOBJ_JOINT, j);
      throw mismatch("a joint '" + std::string(joint ? joint : "") +
                     "' that is not one of the planar coordinates");
    }
    mj_->qadr[dof] = m->jnt_qposadr[j];
  }
  std::vector<int> coord_of_joint(m->njnt);
  for (int j = 0; j < m->njnt; ++j)
    for (int c = 0; c < model.nq; ++c)
      if (mj_->qadr[c] == m->jnt_qposadr[j]) coord_of_joint[j] = c;
  mj_->actuator.assign(model.nu, -1);
  for (int a = 0; a < m->nu; ++a) {
    if (m->actuator_trntype[a] != mjTRN_JOINT) throw mismatch("an actuator that drives no joint");
    const int c = coord_of_joint[m->actuator_trnid[2 * a]];
    for (int u = 0; u < model.nu; ++u)
      if (model.motor_dof[u] == c) mj_->actuator[u] = a;
  }
  for (int u = 0; u < model.nu; ++u)
    if (mj_->actuator[u] < 0) throw mismatch("no actuator for motor '" + model.motor_name[u] + "'");
}

MujocoWorld::~MujocoWorld() = default;

void MujocoWorld::set_state(std::span<const double> q, std::span<const double> qdot) {
  mjModel* m = mj_->m.get();
  mjData* d = mj_->d.get();
  // A reset clears the solver's warm start too, so an episode does not depend on the last one.
  mj_resetData(m, d);
  for (int c = 0; c < model_.nq; ++c) {
    d->qpos[mj_->qadr[c]] = q[c];
    d->qvel[mj_->qadr[c]] = qdot[c];
  }
  mj_forward(m, d);
}

void MujocoWorld::get_state(std::span<double> q, std::span<double> qdot) const {
  const mjData* d = mj_->d.get();
  for (int c = 0; c < model_.nq; ++c) {
    q[c] = d->qpos[mj_->qadr[c]];
    qdot[c] = d->qvel[mj_->qadr[c]];
  }
}

bool MujocoWorld::step(std::span<const double> ctrl) {
  mjModel* m = mj_->m.get();
  mjData* d = mj_->d.get();
  for (int u = 0; u < model_.nu; ++u) d->ctrl[mj_->actuator[u]] = ctrl[u];
  // MuJoCo resets the data itself on a bad qpos, qvel or qacc; its warning counters tell.
  const int bad_before = bad_state_warnings(d);
  mj_step(m, d);
  if (bad_state_warnings(d) != bad_before) return false;
  for (int i = 0; i < m->nq; ++i)
    if (!std::isfinite(d->qpos[i]) || !std::isfinite(d->qvel[i])) return false;
  return true;
}

void MujocoWorld::kinematics(std::vector<BodyKinematics>& out) {
  const mjModel* m = mj_->m.get();
  mjData* d = mj_->d.get();
  // mj_step leaves positions and velocities of the state it started from; recompute them for
  // the state it ended in, as Bullet's world reports.
  mj_kinematics(m, d);
  mj_comPos(m, d);
  mj_comVel(m, d);
  out.resize(model_.nbody);
  for (int b = 0; b < model_.nbody; ++b) {
    const int id = b + 1;
    mjtNum vel[6];
    mj_objectVelocity(m, d, mjOBJ_BODY, id, vel, 0);
    BodyKinematics& k = out[b];
    k.pos = Eigen::Vector3d(d->xpos[3 * id], d->xpos[3 * id + 1], d->xpos[3 * id + 2]);
    // mj_objectVelocity gives a body's velocity at its centre of mass; the observation wants it
    // at the frame origin, as mujoco-py's xvelp (the body Jacobian at xpos) gave the benchmark.
    const Eigen::Vector3d com(d->xipos[3 * id], d->xipos[3 * id + 1], d->xipos[3 * id + 2]);
    k.angvel = Eigen::Vector3d(vel[0], vel[1], vel[2]);
    k.linvel = Eigen::Vector3d(vel[3], vel[4], vel[5]) + k.angvel.cross(k.pos - com);
    const mjtNum* x = d->xquat + 4 * id;
    k.quat = Eigen::Quaterniond(x[0], x[1], x[2], x[3]).normalized();
  }
}

int MujocoWorld::num_contacts() const {
  const mjData* d = mj_->d.get();
  int n = 0;
  for (int i = 0; i < d->ncon; ++i)
    if (d->contact[i].dist <= 0) ++n;
  return n;
}

}  // namespace anymorph::sim
