#include "rl/critic_probe.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <stdexcept>

#include "core/rng.h"
#include "morphologies/library.h"
#include "rl/checkpoint.h"
#include "rl/run_io.h"
#include "rl/td3.h"
#include "rl/trainer.h"
#include "sim/env.h"
#include "sim/vec_env.h"

namespace anymorph::rl {

namespace {

// States the actor visits: deterministic actions plus the run's exploration noise, so that the
// states are the ones the actor update is applied to; an episode that ends is restarted.
std::vector<float> visited_states(Td3Learner& learner, const Td3Config& cfg, sim::VecEnv& envs,
                                  const MorphSpec& spec, int n, uint64_t seed) {
  const int S = spec.obs_dim(), A = spec.act_dim();
  constexpr int kStride = 5;  // steps between kept states, so they are not near copies
  core::Rng rng(seed);
  std::vector<float> states, obs(S), act(A);
  std::vector<std::vector<double>> action(1, std::vector<double>(A));
  std::vector<sim::StepResult> results(1);
  const int only[] = {0};
  envs.start(0, seed);
  for (int t = 0; int(states.size()) < n * S; ++t) {
    if (envs.env(0).done()) envs.start(0, seed + uint64_t(t));
    envs.observation_f32(0, obs);
    if (t % kStride == kStride - 1) states.insert(states.end(), obs.begin(), obs.end());
    learner.act(spec, obs.data(), 1, act.data());
    for (int j = 0; j < A; ++j)
      action[0][j] = std::clamp(double(act[j]) + cfg.expl_noise * rng.normal(), -1.0, 1.0);
    envs.step_some(only, action, results);
  }
  return states;
}

}  // namespace

CriticProbeResult probe_critic(const std::string& run_dir, const CriticProbeOptions& opt) {
  if (opt.states < 1) throw std::invalid_argument("--states must be positive");
  for (double h : opt.steps)
    if (!(h > 0) || !std::isfinite(h))
      throw std::invalid_argument("finite-difference steps must be positive and finite");
  const Td3Config cfg = read_run_config(run_dir);
  const std::vector<morph::Morphology> morphs = training_morphologies(cfg);
  Td3Learner learner(cfg, network_spec_for(cfg, morph::max_children(morphs)));
  const Checkpoint ck = Checkpoint::load(run_dir + "/checkpoint.bin");
  learner.deserialize(ck.get("learner"));
  omp_set_num_threads(opt.threads);

  CriticProbeResult out;
  out.run = run_dir;
  out.critic = effective_critic(cfg);
  out.act_k_max = cfg.critic_act_k_max;
  for (std::size_t k = 0; k < morphs.size(); ++k) {
    // The probe seeds its episodes itself, so the runner's own seed goes unused.
    sim::VecEnv envs({morphs[k]}, 1, 0, {resolve(cfg).physics, resolve(cfg).observation});
    const MorphSpec spec = spec_of(envs.env(0), morphs[k]);
    const int B = opt.states, A = spec.act_dim();
    const std::vector<float> s = visited_states(learner, cfg, envs, spec, B, opt.seed + k);
    std::vector<float> a(std::size_t(B) * A), g(a.size()), ap(a.size());
    std::vector<float> qp(B), qm(B), q0(B);
    learner.act(spec, s.data(), B, a.data());
    learner.critic_value_and_grad(spec, s.data(), a.data(), B, q0.data(), g.data());
    for (double h : opt.steps) {
      std::vector<double> fd(a.size());
      for (int j = 0; j < A; ++j) {
        for (int sign : {1, -1}) {
          ap = a;
          for (int i = 0; i < B; ++i) ap[std::size_t(i) * A + j] += float(sign * h);
          learner.critic_value_and_grad(spec, s.data(), ap.data(), B,
                                        sign > 0 ? qp.data() : qm.data(), nullptr);
        }
        for (int i = 0; i < B; ++i)
          fd[std::size_t(i) * A + j] = (double(qp[i]) - double(qm[i])) / (2 * h);
      }
      CriticProbeRow row{morphs[k].name, h, 0, 0, 0, 0};
      int agree = 0;
      for (int i = 0; i < B; ++i) {
        double dot = 0, gg = 0, ff = 0;
        for (int j = 0; j < A; ++j) {
          const double gi = g[std::size_t(i) * A + j], fi = fd[std::size_t(i) * A + j];
          dot += gi * fi, gg += gi * gi, ff += fi * fi;
          agree += (gi > 0) == (fi > 0);
        }
        row.cosine += (gg > 0 && ff > 0 ? dot / std::sqrt(gg * ff) : 0) / B;
        row.grad_norm += std::sqrt(gg) / B;
        row.fd_norm += std::sqrt(ff) / B;
      }
      row.sign_agree = double(agree) / double(B * A);
      out.rows.push_back(row);
    }
  }
  return out;
}

std::string critic_probe_table(const CriticProbeResult& r) {
  std::ostringstream os;
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "critic %s (action features up to %g rad per unit) of %s: dJ/da against finite "
                "differences of J = mean_j Q1_j\n",
                r.critic.c_str(), r.act_k_max, r.run.c_str());
  os << buf;
  std::snprintf(buf, sizeof buf, "  %-22s %8s %8s %10s %10s %10s\n", "morphology", "h", "cosine",
                "same sign", "|dJ/da|", "|FD|");
  os << buf;
  for (const auto& row : r.rows) {
    std::snprintf(buf, sizeof buf, "  %-22s %8g %8.3f %10.3f %10.4g %10.4g\n", row.morph.c_str(),
                  row.h, row.cosine, row.sign_agree, row.grad_norm, row.fd_norm);
    os << buf;
  }
  return os.str();
}

std::string critic_probe_json(const CriticProbeResult& r) {
  std::ostringstream os;
  os.precision(6);
  os << "{\"run\": \"" << r.run << "\", \"critic\": \"" << r.critic
     << "\", \"act_k_max\": " << r.act_k_max << ", \"rows\": [";
  for (std::size_t i = 0; i < r.rows.size(); ++i) {
    const auto& row = r.rows[i];
    os << (i ? ", " : "") << "{\"morph\": \"" << row.morph << "\", \"h\": " << row.h
       << ", \"cosine\": " << row.cosine << ", \"sign_agree\": " << row.sign_agree
       << ", \"grad_norm\": " << row.grad_norm << ", \"fd_norm\": " << row.fd_norm << "}";
  }
  os << "]}";
  return os.str();
}

}  // namespace anymorph::rl
