// The training run: lockstep collection of one episode per training morphology, then the
// AnyMorph update schedule, with checkpoints, CSV logs and a progress line.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "morphologies/morphology.h"
#include "rl/run_io.h"
#include "rl/td3.h"

namespace anymorph::rl {

// The training morphologies of a config: cfg.morphs (names or MJCF paths) if set, else the
// task's train split, then cfg.add_morphs, less the validation bodies. Throws if an added body is
// or shares the structure of one of the task's held-out bodies.
std::vector<morph::Morphology> training_morphologies(const Td3Config& cfg);
// The validation bodies of a config (cfg.validation resolved; usually none).
std::vector<morph::Morphology> validation_morphologies(const Td3Config& cfg);
// Whether `split_morphologies(cfg, "test")` has bodies: a task with held-out ones, not --morphs.
bool has_test_split(const Td3Config& cfg);
// "train" (as above), "validation" (an error for runs without) or "test" (the task's held-out
// bodies; an error for --morphs runs or tasks without a test split).
std::vector<morph::Morphology> split_morphologies(const Td3Config& cfg, const std::string& split);

struct TrainOptions {
  std::string out_dir;     // runs/NAME: checkpoint.bin, actor.safetensors, log.csv, config.*
  bool resume = false;     // continue from out_dir/checkpoint.bin
  bool quiet = false;      // no progress line
  double max_minutes = 0;  // > 0: stop (with a checkpoint) after the first round past this time
  // Called after each checkpoint with the environment step count (tests use it to stop a run).
  std::function<void(int64_t)> on_checkpoint;
};

struct TrainSummary {
  int64_t env_steps = 0;
  int64_t updates = 0;
  int64_t rounds = 0;
  std::vector<double> last_returns;  // per training morphology, last round
};

TrainSummary train(const Td3Config& cfg, const TrainOptions& opt);

}  // namespace anymorph::rl
