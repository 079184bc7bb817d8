// TD3 for AnyMorph and its baselines, read top to bottom: networks, critic update, actor update.
// The collection schedule that calls train() lives in rl/trainer.cpp.
#include "rl/td3.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include "morphologies/tokens.h"

namespace anymorph::rl {

using policy::Kind;
using policy::Network;

std::string effective_critic(const Td3Config& cfg) {
  if (cfg.critic == "auto") return cfg.model == "anymorph" ? "smp" : cfg.model;
  if (cfg.critic.empty()) return cfg.model;
  policy::check_family(cfg.critic, "--critic");
  return cfg.critic;
}

double effective_lr(const Td3Config& cfg) {
  if (cfg.lr >= 0) return cfg.lr;
  return cfg.model == "anymorph" ? 5e-5 : 1e-4;  // docs/method.md, TD3 settings
}

double effective_grad_clip(const Td3Config& cfg) {
  if (cfg.grad_clip >= 0) return cfg.grad_clip;
  return cfg.model == "smp" ? 0.0 : 0.1;  // SMP's released code does not clip
}

ResolvedTd3 resolve(const Td3Config& cfg) {
  policy::check_family(cfg.model, "--model");
  ResolvedTd3 r;
  if (cfg.update_order == "sequential")
    r.update_order = UpdateOrder::sequential;
  else if (cfg.update_order == "interleaved")
    r.update_order = UpdateOrder::interleaved;
  else
    throw std::invalid_argument("--update-order must be sequential or interleaved, not '" +
                                cfg.update_order + "'");
  try {
    r.matmul_precision = policy::parse_matmul_precision(cfg.matmul_precision);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(std::string("--matmul-precision: ") + e.what());
  }
  r.critic_family = effective_critic(cfg);
  r.lr = effective_lr(cfg);
  r.grad_clip = effective_grad_clip(cfg);
  try {
    r.physics = sim::parse_physics(cfg.physics);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(std::string("--physics: ") + e.what());
  }
  sim::require_physics(r.physics);
  try {
    r.observation = sim::parse_observation(cfg.observation);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(std::string("--observation: ") + e.what());
  }
  return r;
}

namespace {
policy::ModelConfig preset_config(const std::string& preset) {
  if (preset == "paper") return policy::ModelConfig::paper();
  if (preset == "small") return policy::ModelConfig::small();
  if (preset == "medium") return policy::ModelConfig::medium();
  if (preset == "tiny") {
    // For tests and smoke runs only: every code path of the paper model at a negligible cost.
    policy::ModelConfig c = policy::ModelConfig::small();
    c.D = 8, c.M = 8, c.d_model = 16, c.heads = 2, c.ff = 32, c.layers = 1;
    return c;
  }
  throw std::invalid_argument("unknown preset '" + preset +
                              "' (expected paper, medium, small or tiny)");
}
}  // namespace

policy::ModelConfig model_config_for(const Td3Config& cfg) {
  policy::ModelConfig c = preset_config(cfg.preset);
  c.act_k_max = cfg.critic_act_k_max;
  c.obs_k_max = cfg.obs_k_max;
  c.validate();
  return c;
}

policy::NetworkSpec network_spec_for(const Td3Config& cfg, int max_children) {
  policy::check_family(cfg.model);
  policy::NetworkSpec s;
  s.family = cfg.model;
  s.anymorph = model_config_for(cfg);  // also rejects an unknown preset
  if (cfg.preset == "paper") {
    s.amorpheus = policy::AmorpheusConfig::paper();
    s.smp = policy::SmpConfig::paper();
  } else if (cfg.preset == "medium") {
    s.amorpheus = policy::AmorpheusConfig::medium();
    s.smp = policy::SmpConfig::medium();
  } else if (cfg.preset == "small") {
    s.amorpheus = policy::AmorpheusConfig::small();
    s.smp = policy::SmpConfig::small();
  } else {  // tiny: tests and smoke runs
    s.amorpheus = {morph::kObsPerBody, 16, 2, 32, 1};
    s.smp = {morph::kObsPerBody, 8, 16, 32, 32, 2};
  }
  s.smp.max_children = std::max(1, max_children);
  return s;
}

// --- networks -----------------------------------------------------------------------------------
// Actor pi(s) -> a in [-1, 1]^N_A; twin critics Q_i(s, a) -> one value per motor; a target copy of
// each, initialised equal to it.
Td3Learner::Td3Learner(const Td3Config& cfg, const policy::NetworkSpec& spec)
    : cfg_(cfg),
      td3_(resolve(cfg)),
      spec_(spec),
      critic_spec_([&] {
        policy::NetworkSpec c = spec;
        c.family = td3_.critic_family;
        return c;
      }()),
      actor_(policy::make_network<float>(spec, Kind::Actor)),
      actor_target_(policy::make_network<float>(spec, Kind::Actor)),
      critic1_(policy::make_network<float>(critic_spec_, Kind::Critic)),
      critic2_(policy::make_network<float>(critic_spec_, Kind::Critic)),
      critic1_target_(policy::make_network<float>(critic_spec_, Kind::Critic)),
      critic2_target_(policy::make_network<float>(critic_spec_, Kind::Critic)),
      actor_opt_(actor_->params().size(), {.lr = td3_.lr}),
      critic_opt_(critic1_->params().size() + critic2_->params().size(), {.lr = td3_.lr}),
      sample_rng_(core::stream_seed(cfg.seed, 11)),
      noise_rng_(core::stream_seed(cfg.seed, 12)),
      ws_actor_(actor_->make_workspace()),
      ws_target_actor_(actor_->make_workspace()),
      ws_q1_(critic1_->make_workspace()),
      ws_q2_(critic1_->make_workspace()),
      ws_q1t_(critic1_->make_workspace()),
      ws_q2t_(critic1_->make_workspace()) {
  if (spec.family != cfg.model)
    throw std::invalid_argument("Td3Learner: the config names model " + cfg.model +
                                ", the network spec " + spec.family);
  for (policy::Network<float>* n : {actor_.get(), actor_target_.get(), critic1_.get(),
                                    critic2_.get(), critic1_target_.get(), critic2_target_.get()}) {
    n->set_matmul_precision(td3_.matmul_precision);
    n->set_observation(sim::observation_name(td3_.observation));
  }
  actor_->init(cfg.seed * 4 + 1);
  critic1_->init(cfg.seed * 4 + 2);
  critic2_->init(cfg.seed * 4 + 3);
  actor_target_->copy_params_from(*actor_);
  critic1_target_->copy_params_from(*critic1_);
  critic2_target_->copy_params_from(*critic2_);
}

Td3Learner::Td3Learner(const Td3Config& cfg, const policy::ModelConfig& mcfg)
    : Td3Learner(cfg, [&] {
        policy::NetworkSpec s;
        s.anymorph = mcfg;
        return s;
      }()) {}

std::vector<Network<float>*> Td3Learner::networks() {
  return {actor_.get(),   actor_target_.get(),   critic1_.get(),
          critic2_.get(), critic1_target_.get(), critic2_target_.get()};
}

void Td3Learner::act(const MorphSpec& spec, const float* state, int batch, float* action) {
  actor_->forward(*ws_actor_, spec.inputs(state, nullptr, batch), action);
}

// --- one critic update
// ----------------------------------------------------------------------------
//   a'  = clip(pi_target(s') + clip(N(0, policy_noise), +-noise_clip), -1, 1)
//   y_j = r + discount * not_done * min(Q1_target(s', a')_j, Q2_target(s', a')_j)   per motor j
//   L   = mean_bj (Q1(s, a)_bj - y_bj)^2 + mean_bj (Q2(s, a)_bj - y_bj)^2
void Td3Learner::critic_update(const MorphSpec& spec, const Batch& b, UpdateStats& stats) {
  const int B = b.size, A = spec.act_dim();
  const std::size_t n = std::size_t(B) * A;
  next_action_.resize(n);
  q1t_.resize(n), q2t_.resize(n), y_.resize(n), q1_.resize(n), q2_.resize(n);
  dq1_.resize(n), dq2_.resize(n);

  actor_target_->forward(*ws_target_actor_, spec.inputs(b.next_obs.data(), nullptr, B),
                         next_action_.data());
  for (std::size_t i = 0; i < n; ++i) {
    const double eps =
        std::clamp(cfg_.policy_noise * noise_rng_.normal(), -cfg_.noise_clip, cfg_.noise_clip);
    next_action_[i] = float(std::clamp(double(next_action_[i]) + eps, -1.0, 1.0));
  }
  critic1_target_->forward(*ws_q1t_, spec.inputs(b.next_obs.data(), next_action_.data(), B),
                           q1t_.data());
  critic2_target_->forward(*ws_q2t_, spec.inputs(b.next_obs.data(), next_action_.data(), B),
                           q2t_.data());
  for (int i = 0; i < B; ++i)
    for (int j = 0; j < A; ++j) {
      const std::size_t k = std::size_t(i) * A + j;
      y_[k] = b.reward[i] + float(cfg_.discount) * b.not_done[i] * std::min(q1t_[k], q2t_[k]);
    }

  critic1_->forward(*ws_q1_, spec.inputs(b.obs.data(), b.act.data(), B), q1_.data());
  critic2_->forward(*ws_q2_, spec.inputs(b.obs.data(), b.act.data(), B), q2_.data());
  double loss = 0, qsum = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const double e1 = double(q1_[k]) - y_[k], e2 = double(q2_[k]) - y_[k];
    loss += e1 * e1 + e2 * e2;
    qsum += q1_[k];
    dq1_[k] = float(2 * e1 / double(n));
    dq2_[k] = float(2 * e2 / double(n));
  }
  critic1_->zero_grad();
  critic2_->zero_grad();
  critic1_->backward(*ws_q1_, dq1_.data(), {});
  critic2_->backward(*ws_q2_, dq2_.data(), {});
  // Both critics are one parameter group, as torch's clip_grad_norm_(q1 + q2) and one Adam.
  if (td3_.grad_clip > 0)
    policy::clip_grad_norm<float>({critic1_->grads(), critic2_->grads()}, td3_.grad_clip);
  critic_opt_.step(
      {{critic1_->params(), critic1_->grads()}, {critic2_->params(), critic2_->grads()}});

  stats.critic_loss += loss / double(n);
  stats.q_mean += qsum / double(n);
  ++stats.critic_updates;
  ++critic_updates_;
}

// --- one actor update
// -------------------------------------------------------------------------------
//   L = -mean_bj Q1(s, pi(s))_bj ; the gradient reaches pi through d(Q1)/d(a) only, so the critic
//   computes no weight gradients and no backward through its encoder (which never sees a).
//   Then every target moves towards its network: theta' = (1 - tau) theta' + tau theta.
void Td3Learner::actor_update(const MorphSpec& spec, const Batch& b, UpdateStats& stats) {
  const int B = b.size, A = spec.act_dim();
  const std::size_t n = std::size_t(B) * A;
  pi_.resize(n), q1_.resize(n), dq1_.resize(n), dpi_.resize(n);

  actor_->forward(*ws_actor_, spec.inputs(b.obs.data(), nullptr, B), pi_.data());
  critic1_->forward(*ws_q1_, spec.inputs(b.obs.data(), pi_.data(), B), q1_.data());
  double q = 0;
  for (std::size_t k = 0; k < n; ++k) q += q1_[k];
  std::fill(dq1_.begin(), dq1_.end(), float(-1.0 / double(n)));
  std::fill(dpi_.begin(), dpi_.end(), 0.f);
  critic1_->backward(*ws_q1_, dq1_.data(), {.param_grads = false, .d_action = dpi_.data()});
  actor_->zero_grad();
  actor_->backward(*ws_actor_, dpi_.data(), {});
  if (td3_.grad_clip > 0) policy::clip_grad_norm<float>({actor_->grads()}, td3_.grad_clip);
  actor_opt_.step({{actor_->params(), actor_->grads()}});

  policy::polyak_update<float>(actor_target_->params(), actor_->params(), cfg_.tau);
  policy::polyak_update<float>(critic1_target_->params(), critic1_->params(), cfg_.tau);
  policy::polyak_update<float>(critic2_target_->params(), critic2_->params(), cfg_.tau);

  stats.actor_loss += -q / double(n);
  ++stats.actor_updates;
}

void Td3Learner::critic_value_and_grad(const MorphSpec& spec, const float* state,
                                       const float* action, int batch, float* q, float* dq_da) {
  const int A = spec.act_dim();
  const std::size_t n = std::size_t(batch) * A;
  q1_.resize(n), dq1_.resize(n);
  critic1_->forward(*ws_q1_, spec.inputs(state, action, batch), q1_.data());
  for (int i = 0; i < batch; ++i) {
    double sum = 0;
    for (int j = 0; j < A; ++j) sum += q1_[std::size_t(i) * A + j];
    q[i] = float(sum / A);
  }
  if (!dq_da) return;
  std::fill(dq1_.begin(), dq1_.end(), float(1.0 / A));
  std::fill(dq_da, dq_da + n, 0.f);
  critic1_->backward(*ws_q1_, dq1_.data(), {.param_grads = false, .d_action = dq_da});
}

namespace {
void check_buffer(const MorphSpec& spec, const ReplayBuffer& buffer) {
  if (buffer.obs_dim() != spec.obs_dim() || buffer.act_dim() != spec.act_dim())
    throw std::logic_error("Td3Learner: buffer and morphology sizes differ for " + spec.name);
}
}  // namespace

void Td3Learner::train(const MorphSpec& spec, const ReplayBuffer& buffer, int64_t n,
                       UpdateStats& stats) {
  check_buffer(spec, buffer);
  for (int64_t it = 0; it < n; ++it) {
    buffer.sample(cfg_.batch_size, sample_rng_, batch_);
    update(spec, batch_, stats);
  }
}

void Td3Learner::update(const MorphSpec& spec, const Batch& b, UpdateStats& stats) {
  critic_update(spec, b, stats);
  if (critic_updates_ % cfg_.policy_freq == 0) actor_update(spec, b, stats);
}

void Td3Learner::train_interleaved(std::span<const MorphSpec> specs,
                                   std::span<const ReplayBuffer> buffers, int64_t n,
                                   UpdateStats& stats) {
  if (specs.size() != buffers.size())
    throw std::logic_error("Td3Learner::train_interleaved: one buffer per morphology");
  for (std::size_t k = 0; k < specs.size(); ++k) check_buffer(specs[k], buffers[k]);
  for (int64_t it = 0; it < n; ++it) {
    const bool actor_round = (it + 1) % cfg_.policy_freq == 0;
    for (std::size_t k = 0; k < specs.size(); ++k) {
      buffers[k].sample(cfg_.batch_size, sample_rng_, batch_);
      critic_update(specs[k], batch_, stats);
      if (actor_round) actor_update(specs[k], batch_, stats);
    }
  }
}

// --- checkpoint state
// ---------------------------------------------------------------------------------
namespace {
template <class T>
void put_span(std::ostream& os, std::span<const T> s) {
  const uint64_t n = s.size();
  os.write(reinterpret_cast<const char*>(&n), sizeof n);
  os.write(reinterpret_cast<const char*>(s.data()), std::streamsize(n * sizeof(T)));
}
template <class T>
void get_span(std::istream& is, std::span<T> s, const char* what) {
  uint64_t n = 0;
  if (!is.read(reinterpret_cast<char*>(&n), sizeof n) || n != s.size())
    throw std::runtime_error(std::string("learner state: ") + what + " has " + std::to_string(n) +
                             " values, expected " + std::to_string(s.size()));
  if (!is.read(reinterpret_cast<char*>(s.data()), std::streamsize(n * sizeof(T))))
    throw std::runtime_error(std::string("learner state: ") + what + " is truncated");
}
}  // namespace

std::string Td3Learner::serialize() const {
  std::ostringstream os(std::ios::binary);
  for (const Network<float>* m : const_cast<Td3Learner*>(this)->networks())
    put_span<float>(os, m->params());
  for (const policy::Adam<float>* o : {&actor_opt_, &critic_opt_}) {
    put_span<float>(os, o->exp_avg());
    put_span<float>(os, o->exp_avg_sq());
    const int64_t t = o->steps();
    os.write(reinterpret_cast<const char*>(&t), sizeof t);
  }
  os.write(reinterpret_cast<const char*>(&critic_updates_), sizeof critic_updates_);
  os << sample_rng_ << '\n' << noise_rng_.engine() << '\n';
  return os.str();
}

void Td3Learner::deserialize(const std::string& bytes) {
  std::istringstream is(bytes, std::ios::binary);
  const char* names[] = {"actor",   "actor_target",   "critic1",
                         "critic2", "critic1_target", "critic2_target"};
  int i = 0;
  for (Network<float>* m : networks()) get_span<float>(is, m->params(), names[i++]);
  for (policy::Adam<float>* o : {&actor_opt_, &critic_opt_}) {
    get_span<float>(is, o->exp_avg_mut(), "adam exp_avg");
    get_span<float>(is, o->exp_avg_sq_mut(), "adam exp_avg_sq");
    int64_t t = 0;
    if (!is.read(reinterpret_cast<char*>(&t), sizeof t))
      throw std::runtime_error("learner state: truncated");
    o->set_steps(t);
  }
  if (!is.read(reinterpret_cast<char*>(&critic_updates_), sizeof critic_updates_))
    throw std::runtime_error("learner state: truncated counters");
  is >> sample_rng_ >> noise_rng_.engine();
  if (!is) throw std::runtime_error("learner state: bad random-number state");
}

}  // namespace anymorph::rl
