#include "rl/evaluate.h"

#include <omp.h>

#include <cstdio>
#include <stdexcept>

#include "core/rng.h"
#include "policy/models/families.h"
#include "rl/run_io.h"
#include "sim/env.h"
#include "sim/vec_env.h"

namespace anymorph::rl {

EvalResult evaluate(const policy::Model<float>* actor, const std::vector<morph::Morphology>& morphs,
                    const EvalOptions& opt) {
  if (!actor) return evaluate(static_cast<const policy::Network<float>*>(nullptr), morphs, opt);
  const policy::AnyMorphNetwork<float> net(*actor);
  return evaluate(&net, morphs, opt);
}

EvalResult evaluate(const policy::Network<float>* actor,
                    const std::vector<morph::Morphology>& morphs, const EvalOptions& opt) {
  if (opt.policy != "actor" && opt.policy != "random" && opt.policy != "zero")
    throw std::invalid_argument("unknown policy '" + opt.policy + "' (actor, random or zero)");
  if (opt.policy == "actor" && !actor) throw std::invalid_argument("evaluate: no actor given");
  if (opt.episodes < 1) throw std::invalid_argument("--episodes must be at least 1");
  EvalResult res;
  res.policy = opt.policy;
  res.physics = sim::physics_name(opt.physics);
  const std::unique_ptr<policy::NetWorkspace> ws = actor ? actor->make_workspace() : nullptr;
  // The actor reads the layout it was trained on; random and zero ignore the observation.
  const sim::Observation layout =
      actor ? sim::parse_observation(actor->observation()) : sim::Observation::benchmark;
  for (std::size_t mi = 0; mi < morphs.size(); ++mi) {
    const int E = opt.episodes;
    // One env per episode; the episodes are seeded here, so the runner's own seed goes unused.
    sim::VecEnv envs(std::vector<morph::Morphology>(E, morphs[mi]), std::max(1, opt.threads), 0,
                     sim::EnvOptions{opt.physics, layout});
    const MorphSpec spec = spec_of(envs.env(0), morphs[mi]);
    const int S = spec.obs_dim(), A = spec.act_dim();
    MorphEval me;
    me.name = envs.env(0).name();
    me.returns.assign(E, 0.0);
    me.lengths.assign(E, 0);
    me.reasons.assign(E, "");
    std::vector<char> alive(E, 1);
    for (int e = 0; e < E; ++e) envs.start(e, opt.seed + 7919 * mi + e);
    std::vector<int> idx;
    std::vector<float> state, act;
    std::vector<std::vector<double>> action(E, std::vector<double>(A, 0.0));
    std::vector<sim::StepResult> out(E);
    core::Rng rng(opt.seed ^ (0xA5A5ull << 32) ^ mi);
    while (true) {
      idx.clear();
      for (int e = 0; e < E; ++e)
        if (alive[e]) idx.push_back(e);
      if (idx.empty()) break;
      const int B = int(idx.size());
      // The episodes still running share one batched forward pass.
      if (opt.policy == "actor") {
        state.resize(std::size_t(B) * S);
        act.resize(std::size_t(B) * A);
        for (int b = 0; b < B; ++b)
          envs.observation_f32(idx[b], std::span<float>(state).subspan(std::size_t(b) * S, S));
        actor->forward(*ws, spec.inputs(state.data(), nullptr, B), act.data());
        for (int b = 0; b < B; ++b)
          for (int j = 0; j < A; ++j) action[idx[b]][j] = act[std::size_t(b) * A + j];
      } else if (opt.policy == "random") {
        for (int e : idx)
          for (int j = 0; j < A; ++j) action[e][j] = rng.uniform(-1.0, 1.0);
      }
      envs.step_some(idx, action, out);
      for (int e : idx) {
        me.returns[e] += out[e].reward;
        ++me.lengths[e];
        if (out[e].terminated || out[e].truncated || me.lengths[e] >= opt.max_episode_steps) {
          alive[e] = 0;
          me.reasons[e] = out[e].reason.empty() ? "time limit" : out[e].reason;
        }
      }
    }
    me.ret = mean_ci95(me.returns);
    res.morphs.push_back(std::move(me));
  }
  std::vector<double> means, pooled;
  for (const auto& m : res.morphs) {
    means.push_back(m.ret.mean);
    pooled.insert(pooled.end(), m.returns.begin(), m.returns.end());
  }
  res.overall = mean_ci95(means);
  res.episodes = mean_ci95(pooled);
  return res;
}

std::string eval_table(const EvalResult& r) {
  std::string out;
  char buf[256];
  std::snprintf(buf, sizeof buf, "%-28s %10s %10s %9s %8s\n", "morphology", "mean", "95% CI",
                "episodes", "length");
  out += buf;
  for (const auto& m : r.morphs) {
    double len = 0;
    for (int l : m.lengths) len += double(l) / double(m.lengths.size());
    std::snprintf(buf, sizeof buf, "%-28s %10.1f %10.1f %9d %8.0f\n", m.name.c_str(), m.ret.mean,
                  m.ret.half_width, m.ret.n, len);
    out += buf;
  }
  std::snprintf(buf, sizeof buf, "%-28s %10.1f %10.1f %9d\n", "overall (mean of means)",
                r.overall.mean, r.overall.half_width, r.overall.n);
  out += buf;
  return out;
}

std::string side_by_side_table(const std::vector<EvalResult>& rs) {
  if (rs.empty()) return "";
  std::string out;
  char buf[256];
  std::snprintf(buf, sizeof buf, "%-24s", "morphology");
  out += buf;
  for (const auto& r : rs) {
    std::snprintf(buf, sizeof buf, " %9s%10s", r.policy.c_str(), "");
    out += buf;
  }
  out += "\n";
  auto cell = [&](const MeanCI& m) {
    std::snprintf(buf, sizeof buf, " %9.1f +- %-6.1f", m.mean, m.half_width);
    return std::string(buf);
  };
  for (std::size_t k = 0; k < rs[0].morphs.size(); ++k) {
    std::snprintf(buf, sizeof buf, "%-24s", rs[0].morphs[k].name.c_str());
    out += buf;
    for (const auto& r : rs) out += cell(r.morphs.at(k).ret);
    out += "\n";
  }
  std::snprintf(buf, sizeof buf, "%-24s", "all episodes");
  out += buf;
  for (const auto& r : rs) out += cell(r.episodes);
  return out + "\n";
}

std::string eval_json(const EvalResult& r) {
  std::string out = "{\"split\":\"" + r.split + "\",\"policy\":\"" + r.policy +
                    "\",\"physics\":\"" + r.physics + "\",\"morphs\":[";
  char buf[256];
  for (std::size_t i = 0; i < r.morphs.size(); ++i) {
    const auto& m = r.morphs[i];
    std::snprintf(buf, sizeof buf,
                  "%s{\"morph\":\"%s\",\"mean_return\":%.6g,\"ci95\":%.6g,\"returns\":[",
                  i ? "," : "", m.name.c_str(), m.ret.mean, m.ret.half_width);
    out += buf;
    for (std::size_t e = 0; e < m.returns.size(); ++e) {
      std::snprintf(buf, sizeof buf, "%s%.6g", e ? "," : "", m.returns[e]);
      out += buf;
    }
    out += "],\"lengths\":[";
    for (std::size_t e = 0; e < m.lengths.size(); ++e) {
      if (e) out += ',';
      out += std::to_string(m.lengths[e]);
    }
    out += "]}";
  }
  std::snprintf(
      buf, sizeof buf,
      "],\"overall_mean_return\":%.6g,\"overall_ci95\":%.6g,\"episodes_mean_return\":%.6g,"
      "\"episodes_ci95\":%.6g}",
      r.overall.mean, r.overall.half_width, r.episodes.mean, r.episodes.half_width);
  return out + buf;
}

}  // namespace anymorph::rl
