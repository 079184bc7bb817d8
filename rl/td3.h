// TD3 (Fujimoto et al. 2018) for many morphologies at once, as the AnyMorph paper trains it.
// Every hyperparameter is named and defaulted in Td3Config; the algorithm is td3.cpp, top to
// bottom: the networks, one critic update, one actor update, the collection/update schedule.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "core/rng.h"
#include "policy/models/anymorph.h"
#include "policy/models/families.h"
#include "policy/nn/optim.h"
#include "rl/replay.h"
#include "sim/observation.h"
#include "sim/physics.h"

namespace anymorph::rl {

struct Td3Config {
  // --- run ---
  std::string task = "cheetahs";    // benchmark task (morphologies/tasks.h)
  std::vector<std::string> morphs;  // explicit training morphologies (overrides the task)
  // Bodies trained on besides the task's (or morphs') training split, names or MJCF paths: for
  // widening the training set, e.g. with `anymorph morph lengths` variants. The held-out split
  // stays the task's, and a body with a held-out body's name or structure is refused.
  std::vector<std::string> add_morphs;
  // Bodies held back for model selection (names or MJCF paths): any of them in the training set
  // is taken out of it. Every validation_every steps the actor's deterministic return on them goes
  // to validation.csv, and the best actor so far is kept as actor_best_val.safetensors, so a run
  // can be stopped early on bodies it did not train on without looking at the held-out ones.
  std::vector<std::string> validation;
  int64_t validation_every = 20'000;  // environment steps between validation evaluations
  std::string model = "anymorph";  // family: anymorph, amorpheus or smp (policy/models/families.h)
  std::string preset = "small";    // "paper", "medium", "small" or "tiny" (model_config_for)
  std::string physics = "bullet";  // physics engine: bullet or mujoco (sim/physics.h)
  // Observation layout (sim/observation.h): "restricted" (each joint's raw angle and velocity, as
  // the authors' AnyMorph runs; docs/defaults.md) or "benchmark" (docs/benchmark.md).
  std::string observation = "restricted";
  // Critic family (effective_critic): "auto" pairs the AnyMorph actor with SMP's critic, which
  // freed it from the humanoids' dive (docs/defaults.md), and each baseline with its own;
  // "amorpheus" is the limb critic of the authors' runs, "anymorph" the token critic
  // (docs/method.md, Token critic), which did not learn in our budgets; empty is the model's own
  // family. Runs record the resolved family, never "auto".
  std::string critic = "auto";
  // Token critic only: top phi frequency of its action features (policy::ModelConfig::act_k_max).
  double critic_act_k_max = 1000;
  // AnyMorph actor and token critic: top phi frequency of the observation features
  // (policy::ModelConfig::obs_k_max).
  double obs_k_max = 1000;
  int64_t total_steps = 300'000;  // environment steps, summed over morphologies
  uint64_t seed = 0;
  int threads = 2;                    // environment and learner threads
  int64_t checkpoint_every = 20'000;  // environment steps between checkpoints
  bool save_replay = true;            // store the replay buffers in checkpoints (exact resume)
  int max_episode_steps = 1000;       // time limit (truncation, not termination)
  // --- TD3 (docs/method.md, TD3 settings; docs/defaults.md says where and why we differ) ---
  int batch_size = 64;
  double discount = 0.99;
  double tau = 0.005;                 // Polyak factor of the target networks
  double policy_noise = 0.2;          // target-policy smoothing noise (std)
  double noise_clip = 0.5;            // ... clipped to +-noise_clip
  double expl_noise = 0.126;          // exploration noise (std) on the action
  int policy_freq = 2;                // critic updates per actor (and target) update
  int64_t start_steps = 5'000;        // initial steps of uniform random actions, in total
  int64_t replay_total = 10'000'000;  // transitions, split evenly over the morphologies
  // Order of a round's updates. "sequential" (docs/method.md, Training schedule): all of one
  // morphology's updates, then the next's. "interleaved": the same updates on the same buffers,
  // one morphology after another per update, so the shared networks are not pulled towards each
  // body in turn for a thousand steps at a time.
  std::string update_order = "interleaved";
  // The two settings the paper gives per model. A negative value means the paper's, from
  // effective_lr / effective_grad_clip: AnyMorph lr 5e-5, clip 0.1; Amorpheus lr 1e-4, clip 0.1;
  // SMP lr 1e-4, no clipping. An explicit value applies to any model.
  double lr = 3e-4;       // Adam, actor and critics
  double grad_clip = -1;  // gradient-norm clip (actor and critics separately); 0 disables it
  // Float products of every network (policy/kernels/gemm.h): "highest" (float) or "medium"
  // (bfloat16 operands, float accumulation: faster at the paper's size, ~1e-2 error).
  std::string matmul_precision = "highest";
};

enum class UpdateOrder { sequential, interleaved };  // see Td3Config::update_order

// A Td3Config's string and defaulted settings, interpreted once: what the learner and the trainer
// read instead of the strings.
struct ResolvedTd3 {
  UpdateOrder update_order = UpdateOrder::interleaved;
  policy::MatmulPrecision matmul_precision = policy::MatmulPrecision::highest;
  std::string critic_family;  // anymorph, amorpheus or smp (Td3Config::critic resolved)
  double lr = 0;              // Adam learning rate (Td3Config::lr resolved)
  double grad_clip = 0;       // gradient-norm clip, 0: none (Td3Config::grad_clip resolved)
  sim::Physics physics = sim::Physics::bullet;                  // Td3Config::physics parsed
  sim::Observation observation = sim::Observation::restricted;  // Td3Config::observation parsed
};
// Checks model, critic, update_order and matmul_precision and resolves them with lr and
// grad_clip; throws an error naming the flag of the first bad field.
ResolvedTd3 resolve(const Td3Config& cfg);

// Single fields of resolve(), for callers that need only one.
std::string effective_critic(const Td3Config& cfg);  // throws on an unknown name
double effective_lr(const Td3Config& cfg);
double effective_grad_clip(const Td3Config& cfg);  // 0: no clipping

// Visits every field as (name, reference, help): the one list that the CLI flags, the config
// files and the checkpoint's config check are all generated from.
template <class Cfg, class Visitor>
void visit_fields(Cfg& c, Visitor&& v) {
  v("task", c.task, "benchmark task whose train split is trained on");
  v("morphs", c.morphs, "training morphologies (names or MJCF paths), instead of the task's");
  v("add_morphs", c.add_morphs,
    "extra training morphologies (names or MJCF paths), besides the task's; the held-out split "
    "stays the task's");
  v("validation", c.validation,
    "bodies held back for model selection (names or MJCF paths; taken out of the training set): "
    "validation.csv and actor_best_val.safetensors");
  v("validation_every", c.validation_every, "environment steps between validation evaluations");
  v("model", c.model, "policy family: anymorph, amorpheus or smp");
  v("preset", c.preset, "model size: paper, medium (d 64, 2+2 layers) or small");
  v("physics", c.physics,
    "physics engine: bullet, or mujoco (MuJoCo 2.2, the physics of the published numbers)");
  v("observation", c.observation,
    "observation layout: restricted (each joint's raw angle and velocity, as the authors' "
    "AnyMorph runs) or benchmark (the normalised angle and the joint's range)");
  v("critic", c.critic,
    "critic: auto (AnyMorph: SMP's critic; baselines: their own), anymorph (token critic), "
    "amorpheus (limb critic), smp, or empty (the model's own)");
  v("critic_act_k_max", c.critic_act_k_max,
    "token critic: top phi frequency of the action features (the paper: 1000)");
  v("obs_k_max", c.obs_k_max,
    "AnyMorph: top phi frequency of the observation features (the paper: 1000)");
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
  v("update_order", c.update_order,
    "sequential (the authors' schedule: one morphology's updates after another's) or interleaved");
  v("lr", c.lr, "Adam learning rate (< 0: the paper's, anymorph 5e-5, amorpheus and smp 1e-4)");
  v("grad_clip", c.grad_clip,
    "gradient-norm clip (0: none; < 0: the model's, 0.1 for anymorph and amorpheus, none for smp)");
  v("matmul_precision", c.matmul_precision,
    "float products: highest (float) or medium (bfloat16 operands, float accumulation)");
}

// Applies the preset to a copy of the config's sizes: the AnyMorph model config the run uses.
policy::ModelConfig model_config_for(const Td3Config& cfg);
// The network family and sizes of a run: cfg.model at cfg.preset. `max_children` (SMP's message
// slots) is the most children of a body in the training morphologies (morph::max_children).
policy::NetworkSpec network_spec_for(const Td3Config& cfg, int max_children);

// What the networks need to know about one morphology: its tokens, its limb view and sizes.
struct MorphSpec {
  std::string name;
  std::vector<int64_t> obs_ids;  // [N_S]
  std::vector<int64_t> act_ids;  // [N_A]
  std::vector<int> parent;       // [N_B] body tree in observation order (morph::limb_view)
  std::vector<int> motor_body;   // [N_A] body of each action value
  int obs_dim() const { return int(obs_ids.size()); }
  int act_dim() const { return int(act_ids.size()); }
  policy::LimbView limbs() const { return {parent, motor_body}; }
  // The inputs of a forward over `batch` states (and actions, for a critic).
  policy::NetInputs<float> inputs(const float* state, const float* action, int batch) const {
    return {obs_ids, act_ids, limbs(), state, action, batch};
  }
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
  Td3Learner(const Td3Config& cfg, const policy::NetworkSpec& spec);
  // AnyMorph with these sizes (cfg.model must be anymorph).
  Td3Learner(const Td3Config& cfg, const policy::ModelConfig& mcfg);

  // `n` TD3 updates on minibatches from `buffer`, for morphology `spec`. Every policy_freq-th
  // critic update (counted over the whole run) is followed by an actor update and the Polyak
  // update of all three targets.
  void train(const MorphSpec& spec, const ReplayBuffer& buffer, int64_t n, UpdateStats& stats);
  // One TD3 update on the minibatch `b` of morphology `spec`: the critic update, then the actor
  // and target update when it is a policy_freq-th one. train() runs it on sampled minibatches;
  // `anymorph bench policy` times it on a fixed one.
  void update(const MorphSpec& spec, const Batch& b, UpdateStats& stats);
  // `n` rounds of one update per morphology, in order (update_order = interleaved). In every
  // policy_freq-th round each morphology's critic update is followed by its actor update, so
  // every body trains the actor whatever the number of bodies.
  void train_interleaved(std::span<const MorphSpec> specs, std::span<const ReplayBuffer> buffers,
                         int64_t n, UpdateStats& stats);

  // Deterministic action of the current actor: state [B, N_S] -> action [B, N_A].
  void act(const MorphSpec& spec, const float* state, int batch, float* action);

  // J(s, a) = mean over motors of Q1(s, a) for each of `batch` samples, and dJ/da: state
  // [B, N_S], action [B, N_A] -> q [B], dq_da [B, N_A] (the signal the actor update follows);
  // a null dq_da skips the backward pass.
  void critic_value_and_grad(const MorphSpec& spec, const float* state, const float* action,
                             int batch, float* q, float* dq_da);

  policy::Network<float>& actor() { return *actor_; }
  const policy::Network<float>& actor() const { return *actor_; }
  const policy::Network<float>& critic() const { return *critic1_; }
  const policy::NetworkSpec& spec() const { return spec_; }

  // Every network, optimiser moment and counter, for checkpoints.
  std::string serialize() const;
  void deserialize(const std::string& bytes);

  int64_t total_critic_updates() const { return critic_updates_; }

 private:
  void critic_update(const MorphSpec& spec, const Batch& b, UpdateStats& stats);
  void actor_update(const MorphSpec& spec, const Batch& b, UpdateStats& stats);

  std::vector<policy::Network<float>*> networks();  // the six, in checkpoint order

  Td3Config cfg_;
  ResolvedTd3 td3_;  // resolve(cfg_)
  policy::NetworkSpec spec_;
  policy::NetworkSpec critic_spec_;  // spec_ with the critic's family
  std::unique_ptr<policy::Network<float>> actor_, actor_target_;
  std::unique_ptr<policy::Network<float>> critic1_, critic2_, critic1_target_, critic2_target_;
  policy::Adam<float> actor_opt_, critic_opt_;
  std::mt19937_64 sample_rng_;  // minibatch indices
  core::Rng noise_rng_;         // target-policy noise
  int64_t critic_updates_ = 0;
  // Reused buffers: no allocation once the largest morphology has been seen.
  std::unique_ptr<policy::NetWorkspace> ws_actor_, ws_target_actor_, ws_q1_, ws_q2_, ws_q1t_,
      ws_q2t_;
  Batch batch_;
  std::vector<float> pi_, next_action_, q1_, q2_, q1t_, q2t_, y_, dq1_, dq2_, dpi_;
};

}  // namespace anymorph::rl
