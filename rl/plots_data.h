// The numbers behind the training-curve and zero-shot pictures, read from run directories: runs
// that share a configuration except the seed form one group (one curve, one bar colour).
#pragma once

#include <string>
#include <vector>

#include "rl/stats.h"
#include "rl/td3.h"

namespace anymorph::rl {

struct RunGroup {
  std::string label;              // model, plus the settings that tell the groups apart
  std::vector<std::string> runs;  // run directories, in the order given
  std::vector<uint64_t> seeds;    // [runs]
  Td3Config cfg;                  // the first run's
};

// Reads each run's config.toml; runs whose configs agree on everything but the seed, the step
// budget and the machine settings (threads, checkpointing) are grouped, groups in first-seen order.
std::vector<RunGroup> group_runs(const std::vector<std::string>& run_dirs);

// Mean return over the training morphologies against environment steps; with several seeds the
// runs are interpolated onto a common grid (up to the shortest run) and the band is the 95% CI
// over seeds at each point. `lo`/`hi` are empty for a single run.
struct TrainingCurve {
  std::string label;
  int seeds = 0;
  std::vector<double> steps, mean, lo, hi;
};
TrainingCurve training_curve(const RunGroup& g, int points = 60);

// Per-episode returns of one run's eval_<split>_actor.json (written by `anymorph eval`).
struct EvalFile {
  std::vector<std::string> morphs;
  std::vector<std::vector<double>> returns;  // [morph][episode]
};
EvalFile read_eval_json(const std::string& path);

// Zero-shot bars: for each held-out morphology, the mean over every episode of every seed of the
// group and its 95% CI (over those episodes). Evaluations missing from a run are made first
// (10 episodes, the run's time limit) and written as `anymorph eval` writes them.
struct ZeroShot {
  std::vector<std::string> morphs;         // [M]
  std::vector<std::string> labels;         // [G]
  std::vector<std::vector<MeanCI>> cells;  // [G][M]
  std::vector<MeanCI> overall;             // [G] mean over morphologies, CI over them
};
// physics: "" evaluates each run on its own physics, else on this one (cross-physics zero-shot).
ZeroShot zero_shot(const std::vector<RunGroup>& groups, const std::string& split, int episodes,
                   int threads, const std::string& physics = "");

}  // namespace anymorph::rl
