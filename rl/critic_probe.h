// Does the critic's action gradient point where Q really rises? The actor follows dQ/da alone, so
// a critic whose Q oscillates with the action (high-frequency action features) misleads it even
// when its values fit. The probe compares the analytic dJ/da, J = mean over motors of Q1, with
// central finite differences of J at several step sizes, on states the trained actor visits.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace anymorph::rl {

struct CriticProbeOptions {
  int states = 64;                                   // states per morphology, from actor rollouts
  std::vector<double> steps{1e-3, 1e-2, 0.05, 0.2};  // finite-difference step sizes h
  uint64_t seed = 7;
  int threads = 1;
};

struct CriticProbeRow {
  std::string morph;
  double h = 0;
  double cosine = 0;      // mean over states of cos(dJ/da, finite-difference gradient)
  double sign_agree = 0;  // fraction of (state, motor) where both have the same sign
  double grad_norm = 0;   // mean |dJ/da|
  double fd_norm = 0;     // mean |finite-difference gradient|
};

struct CriticProbeResult {
  std::string run;
  std::string critic;  // the critic family, "anymorph" for the token critic
  double act_k_max = 0;
  std::vector<CriticProbeRow> rows;
};

// Loads `run_dir`'s checkpoint (the learner's critic and actor) and probes every training body.
CriticProbeResult probe_critic(const std::string& run_dir, const CriticProbeOptions& opt);
std::string critic_probe_table(const CriticProbeResult& r);
std::string critic_probe_json(const CriticProbeResult& r);

}  // namespace anymorph::rl
