// The learning benchmark of one task as cells of model x seed under OUT/<model>/seed<k>/. Each
// cell trains (or resumes) up to its step budget or a time limit; a finished cell is evaluated on
// the training and held-out splits, and the random and zero policies once per task under
// OUT/baselines/. The summary is built from every cell found under OUT, so cells may run in
// separate processes, side by side, and over several sittings.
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
  Td3Config base;  // task, step budget and hyperparameters; `model` and `seed` are set per cell
  std::vector<std::string> models{"anymorph"};
  std::vector<uint64_t> seeds{0, 1, 2, 3};
  std::string out_dir;
  int eval_episodes = 10;  // deterministic episodes per morphology, every split and policy
  double max_minutes = 0;  // per cell and per invocation; 0: no limit
  bool robustness = true;  // the corruption experiment on the training split of finished cells
  std::vector<double> fractions = default_fractions();
  bool quiet = false;
};

// An evaluation file reduced to what the summary shows.
struct EvalSummary {
  bool present = false;
  std::vector<std::string> morphs;
  std::vector<double> morph_means;  // [morph]
  double overall = 0;               // mean over morphologies
  MeanCI episodes;                  // every episode pooled
};

// One model x seed cell, as read back from its directory.
struct CellRun {
  std::string model;
  uint64_t seed = 0;
  std::string dir;
  int64_t env_steps = 0, total_steps = 0;
  double wall_s = 0;
  bool finished = false;  // reached its step budget (only then is it evaluated)
  EvalSummary train, test;
  RobustnessResult robust;  // training split; no morphologies when it was not run
  // Cells trained with --validation: the last actor on the validation bodies, and the actor kept
  // at the best validation return (actor_best_val.safetensors, from step best_val_step) on the
  // validation, training and held-out bodies.
  EvalSummary validation;
  EvalSummary best_validation, best_train, best_test;
  int64_t best_val_step = -1;
  // The builds that trained the cell, from sessions.csv (short commits in the order they ran, "+"
  // for uncommitted changes); empty when the cell predates the record.
  std::vector<std::string> builds;
};

// The random and zero policies on the task's splits, shared by every cell.
struct Baselines {
  EvalSummary train_random, train_zero, test_random, test_zero;
};

struct ExperimentResult {
  ExperimentOptions opt;
  std::vector<CellRun> runs;  // every cell under out_dir, models then seeds
  Baselines baselines;
  std::vector<std::string> pictures;  // paths relative to out_dir
};

using PictureMaker = std::function<std::vector<std::string>(const ExperimentResult&)>;

// Trains and evaluates the cells named by opt.models x opt.seeds, then summarises every cell
// under opt.out_dir into summary.md (pictures through the callback: rl/ draws nothing).
ExperimentResult run_experiment(const ExperimentOptions& opt, const PictureMaker& pictures);

// summary.md and the pictures over the cells already under opt.out_dir, training and evaluating
// nothing: for a folder of collected cells. The task, budget and layout it shows are the first
// cell's; opt.eval_episodes and opt.base.threads are used as given. No cells is an error.
ExperimentResult summarize_experiment(const ExperimentOptions& opt, const PictureMaker& pictures);

// The `anymorph experiment` command that runs (or continues) every cell of `model` among
// `cells` into `out`, with the flags its first cell was trained with.
std::string model_command(const std::vector<CellRun>& cells, const std::string& model,
                          const std::string& out);

// Every cell under `out_dir` (directories <model>/seed<k> holding a config.toml).
std::vector<CellRun> collect_cells(const std::string& out_dir);
EvalSummary read_eval_summary(const std::string& path);
// OUT/baselines/eval_<split>_<policy>.json; absent files read as not present.
Baselines read_baselines(const std::string& out_dir);

// summary.md: per model, training and zero-shot return (mean and 95% CI over finished seeds)
// beside the random and zero policies, steps and wall time; zero-shot per held-out morphology;
// corruption AUC; the cells and the command that reproduces each.
std::string summary_markdown(const ExperimentResult& r);

}  // namespace anymorph::rl
