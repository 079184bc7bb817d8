// TD3 (Fujimoto et al. 2018) for many morphologies at once, as the AnyMorph paper trains it.
// Every hyperparameter is named and defaulted in Td3Config; the algorithm is td3.cpp, top to
// bottom: the networks, one critic update, one actor update, the collection/update schedule.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "policy/model.h"
#include "policy/optim.h"
#include "policy/rng.h"
#include "rl/replay.h"

namespace anymorph::rl {

struct Td3Config {
  // --- run ---
  std::string task = "cheetahs";    // benchmark task (morphologies/tasks.h)
  std::vector<std::string> morphs;  // explicit training morphologies (overrides the task)
  std::string model = "anymorph";   // policy family
  std::string preset = "small";     // model size: "paper" or "small" (policy/model.h)
  int64_t total_steps = 200'000;    // environment steps, summed over morphologies
  uint64_t seed = 0;
  int threads = 2;                    // environment and learner threads
  int64_t checkpoint_every = 20'000;  // environment steps between checkpoints
  bool save_replay = true;            // store the replay buffers in checkpoints (exact resume)
  int max_episode_steps = 1000;       // time limit (truncation, not termination)
  // --- TD3 (ANYMORPH.md, "TD3 hyperparameters") ---
  int batch_size = 100;
  double discount = 0.99;
  double tau = 0.046;                 // Polyak factor of the target networks
  double policy_noise = 0.2;          // target-policy smoothing noise (std)
  double noise_clip = 0.5;            // ... clipped to +-noise_clip
  double expl_noise = 0.126;          // exploration noise (std) on the action
  int policy_freq = 2;                // critic updates per actor (and target) update
  int64_t start_steps = 10'000;       // initial steps of uniform random actions
  int64_t replay_total = 10'000'000;  // transitions, split evenly over the morphologies
  double lr = 5e-5;                   // Adam, actor and critics
  double grad_clip = 0.1;             // gradient-norm clip (actor and critics separately);
                                      // <= 0 disables it
};

// Visits every field as (name, reference, help): the one list that the CLI flags, the config
// files and the checkpoint's config check are all generated from.
template <class Cfg, class Visitor>
void visit_fields(Cfg& c, Visitor&& v) {
  v("task", c.task, "benchmark task whose train split is trained on");
  v("morphs", c.morphs, "training morphologies (names or MJCF paths), instead of the task's");
  v("model", c.model, "policy family");
  v("preset", c.preset, "model size: paper or small");
  v("steps", c.total_steps, "environment steps, summed over morphologies");
  v("seed", c.seed, "random seed");
  v("threads", c.threads, "threads for environments and learner");
  v("checkpoint_every", c.checkpoint_every, "environment steps between checkpoints");
  v("save_replay", c.save_replay, "store replay buffers in checkpoints (exact resume)");
  v("max_episode_steps", c.max_episode_steps, "episode time limit");
  v("batch_size", c.batch_size, "minibatch size");
  v("discount", c.discount, "discount factor");
  v("tau", c.tau, "Polyak factor of the target networks");
  v("policy_noise", c.policy_noise, "target-policy smoothing noise std");
  v("noise_clip", c.noise_clip, "target-policy noise clip");
  v("expl_noise", c.expl_noise, "exploration noise std");
  v("policy_freq", c.policy_freq, "critic updates per actor update");
  v("start_steps", c.start_steps, "initial steps of uniform random actions");
  v("replay_total", c.replay_total, "replay capacity, split over morphologies");
  v("lr", c.lr, "Adam learning rate");
  v("grad_clip", c.grad_clip, "gradient-norm clip (<= 0: none)");
}

// Applies the preset to a copy of the config's sizes: the model config the run uses.
policy::ModelConfig model_config_for(const Td3Config& cfg);

// What the networks need to know about one morphology: its tokens and sizes.
struct MorphSpec {
  std::string name;
  std::vector<int64_t> obs_ids;  // [N_S]
  std::vector<int64_t> act_ids;  // [N_A]
  int obs_dim() const { return int(obs_ids.size()); }
  int act_dim() const { return int(act_ids.size()); }
};

// Scalar diagnostics of one update phase.
struct UpdateStats {
  double critic_loss = 0;  // mean over the updates of (mse(Q1, y) + mse(Q2, y))
  double actor_loss = 0;   // mean over the actor updates of -mean(Q1(s, pi(s)))
  double q_mean = 0;       // mean Q1 over the critic updates' batches
  int64_t critic_updates = 0;
  int64_t actor_updates = 0;
};

// The six networks and two optimisers of TD3, with their workspaces. One learner thread drives
// it; each network's forward uses the policy core's own threads.
class Td3Learner {
 public:
  Td3Learner(const Td3Config& cfg, const policy::ModelConfig& mcfg);

  // `n` TD3 updates on minibatches from `buffer`, for morphology `spec`. Every policy_freq-th
  // critic update (counted over the whole run) is followed by an actor update and the Polyak
  // update of all three targets.
  void train(const MorphSpec& spec, const ReplayBuffer& buffer, int64_t n, UpdateStats& stats);

  // Deterministic action of the current actor: state [B, N_S] -> action [B, N_A].
  void act(const MorphSpec& spec, const float* state, int batch, float* action);

  policy::Model<float>& actor() { return actor_; }
  const policy::Model<float>& actor() const { return actor_; }

  // Every network, optimiser moment and counter, for checkpoints.
  std::string serialize() const;
  void deserialize(const std::string& bytes);

  int64_t total_critic_updates() const { return critic_updates_; }

 private:
  void critic_update(const MorphSpec& spec, const Batch& b, UpdateStats& stats);
  void actor_update(const MorphSpec& spec, const Batch& b, UpdateStats& stats);

  Td3Config cfg_;
  policy::Model<float> actor_, actor_target_;
  policy::Model<float> critic1_, critic2_, critic1_target_, critic2_target_;
  policy::Adam<float> actor_opt_, critic_opt_;
  std::mt19937_64 sample_rng_;  // minibatch indices
  policy::Rng noise_rng_;       // target-policy noise
  int64_t critic_updates_ = 0;
  // Reused buffers: no allocation once the largest morphology has been seen.
  policy::Workspace<float> ws_actor_, ws_target_actor_, ws_q1_, ws_q2_, ws_q1t_, ws_q2t_;
  Batch batch_;
  std::vector<float> pi_, next_action_, q1_, q2_, q1t_, q2t_, y_, dq1_, dq2_, dpi_;
};

}  // namespace anymorph::rl
