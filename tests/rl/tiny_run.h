// The training configuration of the RL suites' short runs: one small cheetah, the tiny preset,
// 50-step episodes, 300 steps of which 100 random, a checkpoint every 100 steps.
#pragma once

#include <string>

#include "rl/td3.h"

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

}  // namespace anymorph::test
