// The training configuration of the RL suites' short runs: one small cheetah, the tiny preset,
// 50-step episodes, 300 steps of which 100 random, a checkpoint every 100 steps.
#pragma once

#include <filesystem>
#include <string>

#include "rl/td3.h"
#include "rl/trainer.h"

namespace anymorph::test {

inline rl::Td3Config tiny_config(const std::string& model = "anymorph") {
  rl::Td3Config c;
  c.model = model;
  c.morphs = {"cheetah_2_back"};
  c.preset = "tiny";
  c.total_steps = 300;
  c.start_steps = 100;
  c.max_episode_steps = 50;
  c.checkpoint_every = 100;
  c.batch_size = 16;
  c.threads = 1;
  c.seed = 3;
  return c;
}

// Options of a test run into `dir`: no progress lines.
inline rl::TrainOptions quiet_options(const std::filesystem::path& dir) {
  rl::TrainOptions opt;
  opt.out_dir = dir.string();
  opt.quiet = true;
  return opt;
}

}  // namespace anymorph::test
