// The AnyMorph training schedule, for every model family (docs/method.md, Training schedule): all
// training morphologies collect one episode each in lockstep; then, for each morphology in turn, as
// many TD3 updates on its own buffer as steps were collected in total divided by the number of
// morphologies.
#include "rl/trainer.h"

#include <omp.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "core/rng.h"
#include "morphologies/library.h"
#include "morphologies/tasks.h"
#include "policy/io/safetensors.h"
#include "rl/checkpoint.h"
#include "rl/run_io.h"
#include "sim/env.h"

namespace anymorph::rl {

namespace fs = std::filesystem;

std::vector<morph::Morphology> training_morphologies(const Td3Config& cfg) {
  std::vector<std::string> names = cfg.morphs;
  if (names.empty()) names = morph::find_task(cfg.task).train;
  std::vector<morph::Morphology> out;
  for (const auto& n : names) out.push_back(morph::resolve_morphology(n));
  if (out.empty()) throw std::invalid_argument("no training morphologies");
  return out;
}

std::vector<morph::Morphology> split_morphologies(const rl::Td3Config& cfg,
                                                  const std::string& split) {
  if (split == "train") return rl::training_morphologies(cfg);
  if (split != "test")
    throw std::invalid_argument("--split must be train or test, not '" + split + "'");
  if (!cfg.morphs.empty())
    throw std::invalid_argument(
        "this run trained on --morphs, not a task: it has no test split "
        "(use --morph-list to name held-out bodies)");
  const auto& task = morph::find_task(cfg.task);
  if (task.test.empty())
    throw std::invalid_argument("task " + cfg.task + " has no held-out morphologies");
  std::vector<morph::Morphology> out;
  for (const auto& n : task.test) out.push_back(morph::resolve_morphology(n));
  return out;
}

namespace {

using core::mix_seed;  // the seed of each of a run's streams (core/rng.h)

struct Counters {
  int64_t env_steps = 0;
  int64_t rounds = 0;
  int64_t updates = 0;
  int64_t last_checkpoint = 0;
  double wall_s = 0;  // accumulated over sessions of the run
};

std::string counters_to_string(const Counters& c) {
  std::ostringstream os;
  os.precision(17);
  os << c.env_steps << ' ' << c.rounds << ' ' << c.updates << ' ' << c.last_checkpoint << ' '
     << c.wall_s;
  return os.str();
}
Counters counters_from_string(const std::string& s) {
  Counters c;
  std::istringstream is(s);
  if (!(is >> c.env_steps >> c.rounds >> c.updates >> c.last_checkpoint >> c.wall_s))
    throw std::runtime_error("checkpoint: bad counters section");
  return c;
}

std::string fmt_duration(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  char buf[32];
  const long t = long(s + 0.5);
  if (t >= 3600)
    std::snprintf(buf, sizeof buf, "%ldh%02ldm", t / 3600, (t / 60) % 60);
  else
    std::snprintf(buf, sizeof buf, "%ldm%02lds", t / 60, t % 60);
  return buf;
}

}  // namespace

TrainSummary train(const Td3Config& cfg_in, const TrainOptions& opt) {
  Td3Config cfg = cfg_in;
  policy::check_family(cfg.model, "--model");
  if (cfg.total_steps <= 0) throw std::invalid_argument("--steps must be positive");
  if (cfg.threads < 1) throw std::invalid_argument("--threads must be at least 1");
  if (cfg.batch_size < 1 || cfg.policy_freq < 1 || cfg.max_episode_steps < 1)
    throw std::invalid_argument("batch_size, policy_freq and max_episode_steps must be positive");
  if (cfg.update_order != "sequential" && cfg.update_order != "interleaved")
    throw std::invalid_argument("--update-order must be sequential or interleaved, not '" +
                                cfg.update_order + "'");
  if (opt.out_dir.empty()) throw std::invalid_argument("--out is required");
  omp_set_num_threads(cfg.threads);

  // --- environments, one per training morphology ---
  const std::vector<morph::Morphology> morphs = training_morphologies(cfg);
  const int K = int(morphs.size());
  std::vector<sim::Env> envs;
  std::vector<MorphSpec> specs;
  for (const auto& m : morphs) {
    envs.emplace_back(m);
    specs.push_back(spec_of(envs.back(), m));
  }

  // --- replay: capacity = replay_total / K, never more than this run can fill ---
  const int64_t per_morph = std::max<int64_t>(
      1, std::min(cfg.replay_total / K, cfg.total_steps / K + cfg.max_episode_steps));
  std::vector<ReplayBuffer> buffers;
  for (int k = 0; k < K; ++k)
    buffers.emplace_back(per_morph, specs[k].obs_dim(), specs[k].act_dim());

  // SMP's message slots come from the training bodies; the checkpoint and the exported actor
  // record them, so held-out bodies are run with the same number.
  Td3Learner learner(cfg, network_spec_for(cfg, morph::max_children(morphs)));
  const std::string network_record = policy::spec_to_string(learner.spec());
  Counters ctr;

  // --- run directory: config files, log, checkpoint ---
  fs::create_directories(opt.out_dir);
  const std::string ckpt_path = opt.out_dir + "/checkpoint.bin";
  const std::string log_path = opt.out_dir + "/log.csv";
  if (opt.resume) {
    if (!fs::exists(ckpt_path))
      throw std::runtime_error("cannot resume: " + ckpt_path + " does not exist");
    const Checkpoint ck = Checkpoint::load(ckpt_path);
    const std::string saved = ck.get("config");
    Td3Config saved_cfg = parse_config_toml(saved, ckpt_path);
    if (saved_cfg.model != cfg.model)
      throw std::runtime_error("cannot resume " + opt.out_dir + ": its checkpoint holds a " +
                               saved_cfg.model + " run, not " + cfg.model);
    // Only the step budget may change on resume; anything else would be another experiment.
    saved_cfg.total_steps = cfg.total_steps;
    if (config_to_toml(saved_cfg) != config_to_toml(cfg))
      throw std::runtime_error("cannot resume " + opt.out_dir +
                               ": the checkpoint was written with another configuration (see " +
                               opt.out_dir + "/config.toml); only --steps may change on resume");
    if (ck.has("network") && ck.get("network") != network_record)
      throw std::runtime_error("cannot resume " + opt.out_dir +
                               ": the checkpoint's network differs from this run's:\n" +
                               ck.get("network") + "versus\n" + network_record);
    ctr = counters_from_string(ck.get("counters"));
    learner.deserialize(ck.get("learner"));
    if (ck.has("replay_capacity")) {
      // A run resumed with a larger --steps keeps the buffers it was started with (their size
      // follows the step budget, which may change on resume).
      const int64_t cap = std::stoll(ck.get("replay_capacity"));
      buffers.clear();
      for (int k = 0; k < K; ++k)
        buffers.emplace_back(std::size_t(cap), specs[k].obs_dim(), specs[k].act_dim());
    }
    if (ck.has("replay.0")) {
      for (int k = 0; k < K; ++k) {
        std::istringstream is(ck.get("replay." + std::to_string(k)), std::ios::binary);
        buffers[k].read(is);
      }
    } else if (cfg.save_replay) {
      throw std::runtime_error("checkpoint " + ckpt_path + " has no replay buffers");
    }
    truncate_log(log_path, ctr.env_steps);
  } else if (fs::exists(ckpt_path)) {
    throw std::runtime_error(opt.out_dir +
                             " already holds a run (checkpoint.bin): pass --resume "
                             "to continue it, or choose another --out");
  }
  write_text_file(opt.out_dir + "/config.toml", config_to_toml(cfg));
  write_text_file(opt.out_dir + "/config.json", config_to_json(cfg));
  CsvLog log(log_path, specs, opt.resume);

  auto save_checkpoint = [&]() {
    Checkpoint ck;
    ck.put("config", config_to_toml(cfg));
    ck.put("network", network_record);
    ck.put("replay_capacity", std::to_string(buffers[0].capacity()));
    ck.put("counters", counters_to_string(ctr));
    ck.put("learner", learner.serialize());
    if (cfg.save_replay)
      for (int k = 0; k < K; ++k) {
        std::ostringstream os(std::ios::binary);
        buffers[k].write(os);
        ck.put("replay." + std::to_string(k), os.str());
      }
    ck.save(ckpt_path);
    save_actor(opt.out_dir, learner.actor(), morphs);
    if (opt.on_checkpoint) opt.on_checkpoint(ctr.env_steps);
  };

  // Per-env collection state, reused every round.
  std::vector<std::unique_ptr<policy::NetWorkspace>> ws(K);
  for (auto& w : ws) w = learner.actor().make_workspace();
  std::vector<std::vector<float>> obs_f(K), act_f(K);
  std::vector<std::vector<double>> action(K), prev_obs(K);
  std::vector<sim::StepResult> result(K);
  std::vector<double> ep_return(K);
  std::vector<int> ep_len(K);
  std::vector<char> active(K);

  if (!opt.quiet)
    std::fprintf(
        stderr, "[train] model %s (preset %s): lr %g, gradient clip %s\n", cfg.model.c_str(),
        cfg.preset.c_str(), effective_lr(cfg),
        effective_grad_clip(cfg) > 0 ? std::to_string(effective_grad_clip(cfg)).c_str() : "none");
  TrainSummary summary;
  const auto t_session = std::chrono::steady_clock::now();
  const double wall_before = ctr.wall_s;
  const int64_t steps_before = ctr.env_steps;

  while (ctr.env_steps < cfg.total_steps) {
    const auto t_round = std::chrono::steady_clock::now();
    // --- collect: one episode per morphology, all in lockstep ---
    for (int k = 0; k < K; ++k) {
      envs[k].reset(mix_seed(cfg.seed, 1, uint64_t(ctr.rounds), uint64_t(k)));
      ep_return[k] = 0;
      ep_len[k] = 0;
      active[k] = 1;
    }
    int64_t round_steps = 0;
    int n_active = K;
    while (n_active > 0) {
      const bool random_phase = ctr.env_steps + round_steps < cfg.start_steps;
      // Out of budget: every running episode is cut short here (a truncation, not terminal).
      const bool last_step = ctr.env_steps + round_steps + n_active >= cfg.total_steps;
#pragma omp parallel for schedule(dynamic, 1) num_threads(cfg.threads)
      for (int k = 0; k < K; ++k) {
        if (!active[k]) continue;
        sim::Env& env = envs[k];
        const int A = specs[k].act_dim();
        // Each env's noise comes from its own stream of (round, step): thread-count independent.
        core::Rng rng(
            mix_seed(cfg.seed, 2, uint64_t(ctr.rounds), uint64_t(k) << 20 | uint64_t(ep_len[k])));
        action[k].resize(A);
        prev_obs[k] = env.observation();
        if (random_phase) {
          for (int j = 0; j < A; ++j) action[k][j] = rng.uniform(-1.0, 1.0);
        } else {
          obs_f[k].assign(prev_obs[k].begin(), prev_obs[k].end());
          act_f[k].resize(A);
          learner.actor().forward(*ws[k], specs[k].inputs(obs_f[k].data(), nullptr, 1),
                                  act_f[k].data());
          for (int j = 0; j < A; ++j)
            action[k][j] =
                std::clamp(double(act_f[k][j]) + cfg.expl_noise * rng.normal(), -1.0, 1.0);
        }
        env.step(action[k], result[k]);
        ep_return[k] += result[k].reward;
        ++ep_len[k];
        // A NaN never reaches the buffer: a non-finite step ends the episode unrecorded.
        if (!result[k].nonfinite)
          buffers[k].add(prev_obs[k], action[k], result[k].reward, result[k].obs,
                         result[k].terminated);
        if (result[k].terminated || result[k].truncated || ep_len[k] >= cfg.max_episode_steps ||
            last_step)
          active[k] = 0;
      }
      round_steps += n_active;
      n_active = 0;
      for (int k = 0; k < K; ++k) n_active += active[k];
    }
    ctr.env_steps += round_steps;
    ++ctr.rounds;
    const double collect_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t_round).count();

    // --- learn: round_steps / K updates on each morphology's buffer ---
    const auto t_learn = std::chrono::steady_clock::now();
    UpdateStats stats;
    const int64_t per = round_steps / K;
    if (cfg.update_order == "interleaved")
      learner.train_interleaved(specs, buffers, per, stats);
    else
      for (int k = 0; k < K; ++k) learner.train(specs[k], buffers[k], per, stats);
    ctr.updates += stats.critic_updates;
    const double learn_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t_learn).count();

    ctr.wall_s =
        wall_before +
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t_session).count();
    // --- log ---
    LogRow row;
    row.step = ctr.env_steps;
    row.returns = ep_return;
    row.lengths.assign(ep_len.begin(), ep_len.end());
    row.critic_loss = stats.critic_updates ? stats.critic_loss / stats.critic_updates : NAN;
    row.actor_loss = stats.actor_updates ? stats.actor_loss / stats.actor_updates : NAN;
    row.q_mean = stats.critic_updates ? stats.q_mean / stats.critic_updates : NAN;
    row.env_steps_per_s = round_steps / std::max(collect_s, 1e-9);
    row.updates_per_s = stats.critic_updates / std::max(learn_s, 1e-9);
    row.wall_s = ctr.wall_s;
    log.write(row);
    if (!std::isfinite(row.critic_loss) && stats.critic_updates > 0)
      throw std::runtime_error("training diverged: non-finite critic loss at step " +
                               std::to_string(ctr.env_steps));

    if (!opt.quiet) {
      double mean_ret = 0;
      for (double r : ep_return) mean_ret += r / K;
      const double rate =
          double(ctr.env_steps - steps_before) / std::max(1e-9, ctr.wall_s - wall_before);
      std::fprintf(stderr,
                   "[train] step %lld/%lld (%.1f%%) | %.0f env steps/s | %.1f updates/s | ETA %s | "
                   "mean return %.1f\n",
                   (long long)ctr.env_steps, (long long)cfg.total_steps,
                   100.0 * double(ctr.env_steps) / double(cfg.total_steps), rate, row.updates_per_s,
                   fmt_duration((cfg.total_steps - ctr.env_steps) / rate).c_str(), mean_ret);
    }
    summary.last_returns = ep_return;

    const bool out_of_time =
        opt.max_minutes > 0 && (ctr.wall_s - wall_before) >= 60.0 * opt.max_minutes;
    if (ctr.env_steps - ctr.last_checkpoint >= cfg.checkpoint_every ||
        ctr.env_steps >= cfg.total_steps || out_of_time) {
      ctr.last_checkpoint = ctr.env_steps;
      save_checkpoint();
    }
    if (out_of_time) {
      if (!opt.quiet)
        std::fprintf(stderr,
                     "[train] time limit of %.1f min reached at step %lld; resume with "
                     "--resume to continue\n",
                     opt.max_minutes, (long long)ctr.env_steps);
      break;
    }
  }
  summary.env_steps = ctr.env_steps;
  summary.updates = ctr.updates;
  summary.rounds = ctr.rounds;
  return summary;
}

}  // namespace anymorph::rl
