// The multi-seed experiment of the paper as one call: train (or resume) every model x seed under
// OUT/<model>/seed<k>/, evaluate zero-shot on the held-out split, run the corruption experiment on
// the training split, draw the pictures (through a callback: rl/ draws nothing), write summary.md.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "rl/evaluate.h"
#include "rl/robustness.h"
#include "rl/td3.h"
#include "rl/trainer.h"

namespace anymorph::rl {

// The policy families `model` may name: anymorph, amorpheus, smp (policy::network_families).
const std::vector<std::string>& known_models();

struct ExperimentOptions {
  Td3Config base;  // task, step budget and hyperparameters; `model` and `seed` are set per run
  std::vector<std::string> models{"anymorph"};
  std::vector<uint64_t> seeds{0, 1, 2, 3};
  std::string out_dir;
  int eval_episodes = 10;  // zero-shot episodes per held-out morphology per seed
  std::vector<double> fractions = default_fractions();
  bool quiet = false;
};

struct SeedRun {
  std::string model;
  uint64_t seed = 0;
  std::string dir;
  bool resumed = false;
  int64_t env_steps = 0;
  double wall_s = 0;        // the log's last wall time
  double final_return = 0;  // mean over training morphologies, mean of the last 5 log rows
  bool has_test = false;
  EvalResult zero_shot;     // held-out split, when the task has one
  RobustnessResult robust;  // training split
};

struct ExperimentResult {
  ExperimentOptions opt;
  std::vector<SeedRun> runs;          // models in order, seeds in order
  std::vector<std::string> pictures;  // paths relative to out_dir
};

using PictureMaker = std::function<std::vector<std::string>(const ExperimentResult&)>;

ExperimentResult run_experiment(const ExperimentOptions& opt, const PictureMaker& pictures);

// The tables of summary.md: training return, zero-shot return per held-out morphology,
// corruption AUC per training morphology; means with 95% CIs over seeds.
std::string summary_markdown(const ExperimentResult& r);

}  // namespace anymorph::rl
