#include "rl/physics_compare.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "rl/evaluate.h"
#include "sim/env.h"

namespace anymorph::rl {

namespace {

BackendStats stats_of(const MorphEval& me) {
  BackendStats s;
  s.ret = me.ret;
  const std::vector<double> lengths(me.lengths.begin(), me.lengths.end());
  s.length = mean_ci95(lengths);
  for (const std::string& r : me.reasons) ++s.ended[end_category(r)];
  return s;
}

Drift zero_action_drift(const morph::Morphology& m, uint64_t seed, double seconds) {
  sim::Env bullet(m, {sim::Physics::bullet});
  sim::Env mujoco(m, {sim::Physics::mujoco});
  bullet.reset(seed);
  mujoco.reset(seed);
  const std::vector<double> zero(bullet.act_size(), 0.0);
  const int steps = std::max(1, int(std::lround(seconds / bullet.model().rules.dt())));
  Drift d;
  sim::StepResult rb, rm;
  for (int t = 0; t < steps; ++t) {
    bullet.step(zero, rb);
    mujoco.step(zero, rm);
    const auto qb = bullet.q(), qm = mujoco.q();
    d.torso = std::max(d.torso, std::hypot(qb[0] - qm[0], qb[1] - qm[1]));
    d.root_angle = std::max(d.root_angle, std::abs(qb[2] - qm[2]));
    for (std::size_t i = 3; i < qb.size(); ++i)
      d.joints = std::max(d.joints, std::abs(qb[i] - qm[i]));
    d.seconds = (t + 1) * bullet.model().rules.dt();
    if (bullet.done() || mujoco.done()) break;
  }
  return d;
}

}  // namespace

std::string end_category(const std::string& reason) {
  if (reason == "time limit") return "time limit";
  if (reason.rfind("root z", 0) == 0) return "height";
  if (reason.rfind("root angle", 0) == 0) return "angle";
  if (reason.rfind("state entry", 0) == 0) return "unbounded";
  if (reason.rfind("non-finite", 0) == 0) return "nonfinite";
  return "other";
}

bool means_match(const MeanCI& bullet, const MeanCI& mujoco, double rel, double abs_tol) {
  const double diff = std::abs(bullet.mean - mujoco.mean);
  if (diff <= std::max(rel * std::abs(mujoco.mean), abs_tol)) return true;
  // Standard errors back from the half-widths; Welch's difference with pooled degrees of freedom.
  const auto se = [](const MeanCI& m) {
    return m.n > 1 ? m.half_width / t_quantile_975(m.n - 1) : 0.0;
  };
  const double se_diff = std::hypot(se(bullet), se(mujoco));
  return diff <= t_quantile_975(std::max(1, bullet.n + mujoco.n - 2)) * se_diff;
}

std::vector<BodyCompare> compare_physics(const std::vector<morph::Morphology>& morphs,
                                         const PhysicsCompareOptions& opt) {
  sim::require_physics(sim::Physics::mujoco);
  if (opt.episodes < 1) throw std::invalid_argument("--episodes must be at least 1");
  for (const std::string& p : opt.policies)
    if (p != "zero" && p != "random")
      throw std::invalid_argument("sim compare: unknown policy '" + p + "' (zero or random)");
  std::vector<BodyCompare> rows(morphs.size());
  std::vector<std::string> errors(morphs.size());
#pragma omp parallel for schedule(dynamic, 1) num_threads(opt.threads)
  for (std::size_t i = 0; i < morphs.size(); ++i) {
    try {
      BodyCompare& row = rows[i];
      row.name = morphs[i].name;
      row.family = morphs[i].family;
      for (const std::string& policy : opt.policies) {
        EvalOptions eo;
        eo.policy = policy;
        eo.episodes = opt.episodes;
        eo.seed = opt.seed;
        eo.threads = 1;
        PolicyCompare pc;
        pc.policy = policy;
        eo.physics = sim::Physics::bullet;
        pc.bullet =
            stats_of(evaluate(static_cast<const policy::Network<float>*>(nullptr), {morphs[i]}, eo)
                         .morphs.at(0));
        eo.physics = sim::Physics::mujoco;
        pc.mujoco =
            stats_of(evaluate(static_cast<const policy::Network<float>*>(nullptr), {morphs[i]}, eo)
                         .morphs.at(0));
        pc.return_ok =
            means_match(pc.bullet.ret, pc.mujoco.ret, opt.rel_tolerance, opt.return_tolerance);
        pc.length_ok = means_match(pc.bullet.length, pc.mujoco.length, opt.rel_tolerance, 0);
        row.policies.push_back(std::move(pc));
      }
      row.drift = zero_action_drift(morphs[i], opt.seed, opt.drift_seconds);
    } catch (const std::exception& e) {
      errors[i] = e.what();
    }
  }
  for (const std::string& e : errors)
    if (!e.empty()) throw std::runtime_error(e);
  return rows;
}

namespace {

std::string ended_text(const BackendStats& s) {
  std::string out;
  for (const auto& [k, n] : s.ended) {
    if (!out.empty()) out += ',';
    out += k;
    out += ':';
    out += std::to_string(n);
  }
  return out;
}

}  // namespace

std::string compare_table(const std::vector<BodyCompare>& rows) {
  std::string out;
  char buf[512];
  std::snprintf(buf, sizeof buf, "%-26s %-6s %17s %17s %13s %13s %-4s  %s\n", "morphology",
                "policy", "return mujoco", "return bullet", "length mj", "length bt", "ok",
                "ended (mujoco | bullet)");
  out += buf;
  int ok = 0, total = 0;
  for (const BodyCompare& r : rows) {
    for (const PolicyCompare& p : r.policies) {
      const bool pass = p.return_ok && p.length_ok;
      ok += pass;
      ++total;
      std::snprintf(buf, sizeof buf,
                    "%-26s %-6s %8.1f +- %-6.1f %8.1f +- %-6.1f %6.0f +- %-4.0f %6.0f +- %-4.0f "
                    "%-4s  %s | %s\n",
                    r.name.c_str(), p.policy.c_str(), p.mujoco.ret.mean, p.mujoco.ret.half_width,
                    p.bullet.ret.mean, p.bullet.ret.half_width, p.mujoco.length.mean,
                    p.mujoco.length.half_width, p.bullet.length.mean, p.bullet.length.half_width,
                    pass ? "yes" : (p.return_ok ? "len" : (p.length_ok ? "ret" : "no")),
                    ended_text(p.mujoco).c_str(), ended_text(p.bullet).c_str());
      out += buf;
    }
    std::snprintf(buf, sizeof buf,
                  "%-26s drift over %.2f s of zero action: torso %.3f m, root angle %.3f rad, "
                  "joints %.3f rad\n",
                  "", r.drift.seconds, r.drift.torso, r.drift.root_angle, r.drift.joints);
    out += buf;
  }
  std::snprintf(buf, sizeof buf, "%d of %d body x policy rows match (return and length)\n", ok,
                total);
  return out + buf;
}

std::string compare_json(const std::vector<BodyCompare>& rows, const PhysicsCompareOptions& opt) {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "{\"episodes\":%d,\"seed\":%llu,\"rel_tolerance\":%g,\"return_tolerance\":%g,"
                "\"bodies\":[",
                opt.episodes, static_cast<unsigned long long>(opt.seed), opt.rel_tolerance,
                opt.return_tolerance);
  std::string out = buf;
  const auto backend = [&](const BackendStats& s) {
    std::snprintf(buf, sizeof buf,
                  "{\"mean_return\":%.6g,\"return_ci95\":%.6g,\"mean_length\":%.6g,"
                  "\"length_ci95\":%.6g,\"ended\":{",
                  s.ret.mean, s.ret.half_width, s.length.mean, s.length.half_width);
    std::string o = buf;
    bool first = true;
    for (const auto& [k, n] : s.ended) {
      if (!first) o += ',';
      o += '"';
      o += k;
      o += "\":";
      o += std::to_string(n);
      first = false;
    }
    return o + "}}";
  };
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const BodyCompare& r = rows[i];
    if (i) out += ',';
    out += "{\"morph\":\"" + r.name + "\",\"family\":\"" + r.family + "\",\"policies\":[";
    for (std::size_t k = 0; k < r.policies.size(); ++k) {
      const PolicyCompare& p = r.policies[k];
      if (k) out += ',';
      out += "{\"policy\":\"" + p.policy + "\",\"mujoco\":" + backend(p.mujoco) +
             ",\"bullet\":" + backend(p.bullet) +
             ",\"return_ok\":" + (p.return_ok ? "true" : "false") +
             ",\"length_ok\":" + (p.length_ok ? "true" : "false") + "}";
    }
    std::snprintf(buf, sizeof buf,
                  "],\"drift\":{\"seconds\":%.6g,\"torso_m\":%.6g,\"root_angle_rad\":%.6g,"
                  "\"joints_rad\":%.6g}}",
                  r.drift.seconds, r.drift.torso, r.drift.root_angle, r.drift.joints);
    out += buf;
  }
  return out + "]}";
}

}  // namespace anymorph::rl
