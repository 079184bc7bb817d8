#include "morphologies/variants.h"

#include <cmath>
#include <cstdio>

#include "morphologies/geometry.h"

namespace anymorph::morph {
namespace {

std::vector<bool> subtree_mask(const Morphology& m, int root) {
  // Bodies are in pre-order, so a parent is always seen before its children.
  std::vector<bool> in(m.bodies.size(), false);
  in[static_cast<size_t>(root)] = true;
  for (size_t i = static_cast<size_t>(root) + 1; i < m.bodies.size(); ++i) {
    const int p = m.bodies[i].parent;
    if (p >= 0 && in[static_cast<size_t>(p)]) in[i] = true;
  }
  return in;
}

// Drops the bodies in `removed`; a kept body whose parent is removed gets the nearest kept
// ancestor as parent (its local pose must already be expressed in that ancestor's frame).
Morphology remove_bodies(const Morphology& m, const std::vector<bool>& removed) {
  Morphology out = m;
  out.bodies.clear();
  out.motors.clear();
  std::vector<int> new_index(m.bodies.size(), -1);
  std::vector<int> kept_motor;  // source motor index -> new body index, or -1
  for (size_t i = 0; i < m.bodies.size(); ++i) {
    if (removed[i]) continue;
    Body b = m.bodies[i];
    int p = b.parent;
    while (p >= 0 && removed[static_cast<size_t>(p)]) p = m.bodies[static_cast<size_t>(p)].parent;
    b.parent = p < 0 ? -1 : new_index[static_cast<size_t>(p)];
    b.motor = -1;
    new_index[i] = static_cast<int>(out.bodies.size());
    out.bodies.push_back(std::move(b));
  }
  // Kept motors stay in the source's actuator order.
  for (size_t i = 0; i < m.bodies.size(); ++i) {
    if (removed[i] || m.bodies[i].motor < 0) continue;
    const size_t k = static_cast<size_t>(m.bodies[i].motor);
    if (kept_motor.size() <= k) kept_motor.resize(k + 1, -1);
    kept_motor[k] = new_index[i];
  }
  for (size_t k = 0; k < kept_motor.size(); ++k) {
    if (kept_motor[k] < 0) continue;
    out.bodies[static_cast<size_t>(kept_motor[k])].motor = static_cast<int>(out.motors.size());
    out.motors.push_back(m.motors[k]);
  }
  return out;
}

void shift_root_z(Morphology& m, double dz) {
  Body& root = m.bodies.at(0);
  root.pos[2] += dz;
  if (root.joints.size() >= 2) {
    Joint& z = root.joints[1];
    z.ref += dz * quat_rotate(root.quat, z.axis)[2];
  }
}

std::string fmt(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", v);
  return buf;
}

}  // namespace

int body_index(const Morphology& m, const std::string& name) {
  for (size_t i = 0; i < m.bodies.size(); ++i)
    if (m.bodies[i].name == name) return static_cast<int>(i);
  std::string list;
  for (const Body& b : m.bodies) list += (list.empty() ? "" : ", ") + b.name;
  throw Error(m.name + ": no body named '" + name + "' (bodies: " + list + ")");
}

Morphology prune(const Morphology& m, const std::string& body) {
  const int i = body_index(m, body);
  if (i == 0) throw Error(m.name + ": cannot prune the root body '" + body + "'");
  return remove_bodies(m, subtree_mask(m, i));
}

Morphology splice(const Morphology& m, const std::string& body) {
  const int r = body_index(m, body);
  if (r == 0) throw Error(m.name + ": cannot splice the root body '" + body + "'");
  std::vector<size_t> kids;
  for (size_t i = 0; i < m.bodies.size(); ++i)
    if (m.bodies[i].parent == r) kids.push_back(i);
  if (kids.empty())
    throw Error(m.name + ": cannot splice '" + body + "': it has no child (use prune)");
  const std::vector<Pose> world = body_world_poses(m);
  const Body& rb = m.bodies[static_cast<size_t>(r)];
  const auto anchor = [&](size_t i) {
    const Body& b = m.bodies[i];
    const Vec3 local = b.joints.empty() ? Vec3{0, 0, 0} : b.joints.back().pos;
    return add(world[i].pos, quat_rotate(world[i].quat, local));
  };
  const Vec3 d = sub(anchor(static_cast<size_t>(r)), anchor(kids[0]));
  const Pose& parent = world[static_cast<size_t>(rb.parent)];
  const Vec3 d_parent = quat_rotate(quat_conj(parent.quat), d);
  Morphology out = m;
  for (size_t k : kids) {
    Body& c = out.bodies[k];
    c.pos = add(add(rb.pos, quat_rotate(rb.quat, c.pos)), d_parent);
    c.quat = quat_mul(rb.quat, c.quat);
  }
  std::vector<bool> removed(m.bodies.size(), false);
  removed[static_cast<size_t>(r)] = true;
  out = remove_bodies(out, removed);
  shift_root_z(out, -d[2]);
  return out;
}

Morphology scale_limb(const Morphology& m, const std::string& body, double factor) {
  if (!(factor >= 0.1 && factor <= 10))
    throw Error(m.name + ": scale factor " + fmt(factor) + " for '" + body +
                "' is outside [0.1, 10]");
  const int i = body_index(m, body);
  Morphology out = m;
  Body& b = out.bodies[static_cast<size_t>(i)];
  const Vec3 a = b.joints.empty() ? Vec3{0, 0, 0} : b.joints.back().pos;
  const auto about = [&](const Vec3& p) { return add(a, scale(sub(p, a), factor)); };
  for (Geom& g : b.geoms) {
    g.pos = about(g.pos);
    g.half_length *= factor;
  }
  compute_inertia_from_geoms(b);
  for (Body& c : out.bodies)
    if (c.parent == i) c.pos = about(c.pos);
  return out;
}

Morphology place_lowest_point(const Morphology& m, double z) {
  Morphology out = m;
  shift_root_z(out, z - lowest_point(m));
  return out;
}

Morphology apply_operations(const Morphology& m, const std::vector<Operation>& ops) {
  Morphology out = m;
  for (const Operation& op : ops) {
    switch (op.kind) {
      case Operation::Kind::Prune:
        out = prune(out, op.body);
        break;
      case Operation::Kind::Splice:
        out = splice(out, op.body);
        break;
      case Operation::Kind::Scale:
        out = scale_limb(out, op.body, op.factor);
        break;
    }
  }
  return out;
}

std::string describe(const std::vector<Operation>& ops) {
  std::string s;
  for (const Operation& op : ops) {
    if (!s.empty()) s += ", ";
    switch (op.kind) {
      case Operation::Kind::Prune:
        s += "prune " + op.body;
        break;
      case Operation::Kind::Splice:
        s += "splice " + op.body;
        break;
      case Operation::Kind::Scale:
        s += "scale " + op.body + " " + fmt(op.factor);
        break;
    }
  }
  return s;
}

}  // namespace anymorph::morph
