#include "sim/rules.h"

#include <cmath>
#include <cstdio>
#include <map>
#include <stdexcept>

#include "morphologies/geometry.h"
#include "morphologies/library.h"

namespace anymorph::sim {
namespace {

// The benchmark's own limits (docs/benchmark.md, Terminations).
const std::map<std::string, ZLimits>& walker_table() {
  static const std::map<std::string, ZLimits> t{
      {"walker_2_main", {0.54, 1.74}},   {"walker_3_main", {0.54, 1.74}},
      {"walker_4_main", {0.664, 1.864}}, {"walker_5_main", {0.8, 2.0}},
      {"walker_6_main", {0.8, 2.0}},     {"walker_7_main", {0.8, 2.0}}};
  return t;
}
const std::map<std::string, double>& hopper_table() {
  static const std::map<std::string, double> t{
      {"hopper_3", 0.45}, {"hopper_4", 0.6}, {"hopper_5", 0.95}};
  return t;
}

// Root slide z at reset minus the lowest geom point: how high the root stands.
double stand_height(const morph::Morphology& m) {
  if (m.bodies.empty() || m.bodies[0].joints.size() < 2)
    throw std::invalid_argument("morphology '" + m.name + "': root has no slide z joint");
  return m.bodies[0].joints[1].ref - morph::lowest_point(m);
}

ZLimits derived(const morph::Morphology& m, ZLimits t) {
  return derive_z_limits(t, stand_height(morph::family_template(m.family)), stand_height(m));
}

// A length variant of a body in `table` ends by that body's limits at its own stand height.
template <class Limits>
const Limits* base_limits(const morph::Morphology& m, const std::map<std::string, Limits>& table) {
  if (m.base.empty()) return nullptr;
  const auto it = table.find(m.base);
  return it == table.end() ? nullptr : &it->second;
}

}  // namespace

ZLimits derive_z_limits(ZLimits template_limits, double template_stand, double variant_stand) {
  if (!(template_stand > 0) || !(variant_stand > 0))
    throw std::invalid_argument("termination limits: stand heights must be > 0 (template " +
                                std::to_string(template_stand) + ", variant " +
                                std::to_string(variant_stand) + ")");
  const double lo = template_limits.lo * variant_stand / template_stand;
  return {lo, lo + (template_limits.hi - template_limits.lo)};
}

double step_reward(const Rules& r, double x_before, double x_after,
                   std::span<const double> action) {
  double a2 = 0;
  for (double a : action) a2 += a * a;
  return (x_after - x_before) / r.dt() + r.alive_bonus - r.ctrl_cost * a2;
}

std::string termination_reason(const Rules& r, std::span<const double> q,
                               std::span<const double> qdot) {
  char buf[160];
  if (r.bounded_state) {
    for (size_t i = 0; i < q.size() + qdot.size(); ++i) {
      const double v = i < q.size() ? q[i] : qdot[i - q.size()];
      if (!std::isfinite(v) || (i >= 2 && std::abs(v) >= 100)) {
        std::snprintf(buf, sizeof buf, "state entry %zu (%s) = %g is not bounded by 100", i,
                      i < q.size() ? "q" : "qdot", v);
        return buf;
      }
    }
  }
  const double z = q[1], ang = q[2];
  if (!(z > r.z_lo) || !(z < r.z_hi)) {
    std::snprintf(buf, sizeof buf, "root z = %.4g left (%.4g, %.4g)", z, r.z_lo, r.z_hi);
    return buf;
  }
  if (!(std::abs(ang) < r.max_abs_angle)) {
    std::snprintf(buf, sizeof buf, "root angle |%.4g| >= %.4g", ang, r.max_abs_angle);
    return buf;
  }
  return {};
}

Rules rules_for(const morph::Morphology& m) {
  Rules r;
  r.frame_skip = 4;
  r.max_steps = 1000;
  const std::string& f = m.family;
  if (f == "cheetah") {
    r.timestep = 0.01;
    // Speed matters most here (MuJoCo's Euler at 0.01 s is the fastest anchor) and 4 sweeps
    // rest and limit the cheetah like 10 do (sim/README.md).
    r.solver_iterations = 4;
    r.ctrl_cost = 0.1;
    r.alive_bonus = 0;
    r.q_noise = 0.1;
    r.qdot_noise = 0.1;
    r.gaussian_qdot_noise = true;
    r.limits_source = "cheetah: never terminates";
    return r;
  }
  r.timestep = 0.002;
  r.ctrl_cost = 0.001;
  r.alive_bonus = 1;
  r.q_noise = 0.005;
  r.qdot_noise = 0.005;
  if (f == "walker") {
    r.max_abs_angle = 1;
    ZLimits z;
    if (auto it = walker_table().find(m.name); it != walker_table().end()) {
      z = it->second;
      r.limits_source = "benchmark table";
    } else if (const ZLimits* b = base_limits(m, walker_table())) {
      z = derive_z_limits(*b, stand_height(morph::make_benchmark(m.base)), stand_height(m));
      r.limits_source = "derived from " + m.base + " (its base) by stand height ratio";
    } else {
      z = derived(m, walker_table().at("walker_7_main"));
      r.limits_source = "derived from walker_7_main by stand height ratio";
    }
    r.z_lo = z.lo;
    r.z_hi = z.hi;
  } else if (f == "humanoid") {
    r.max_abs_angle = 1;
    r.z_lo = 0.4;
    r.z_hi = 2.1;
    r.limits_source = "humanoid family constants";
  } else if (f == "hopper") {
    r.max_abs_angle = 1;
    r.bounded_state = true;
    if (auto it = hopper_table().find(m.name); it != hopper_table().end()) {
      r.z_lo = it->second;
      r.limits_source = "benchmark table";
    } else if (const double* b = base_limits(m, hopper_table())) {
      r.z_lo =
          derive_z_limits({*b, 0}, stand_height(morph::make_benchmark(m.base)), stand_height(m)).lo;
      r.limits_source = "derived from " + m.base + " (its base) by stand height ratio";
    } else {
      r.z_lo = derived(m, {hopper_table().at("hopper_5"), 0}).lo;
      r.limits_source = "derived from hopper_5 by stand height ratio";
    }
  } else {
    // A hand-written robot: the file's own timestep, walker-style reward, and an episode that
    // ends only when the robot is fallen over or its state blows up (no height limits, since
    // nothing says how tall it is meant to stand).
    if (!(m.option.timestep > 0) || !std::isfinite(m.option.timestep))
      throw std::invalid_argument("morphology '" + m.name + "': option timestep must be > 0");
    r.timestep = m.option.timestep;
    r.max_abs_angle = 1;
    r.bounded_state = true;
    r.limits_source = "custom: fallen (|root angle| >= 1) or unbounded state";
  }
  return r;
}

}  // namespace anymorph::sim
