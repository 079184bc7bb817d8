// The AnyMorph training schedule, for every model family (docs/method.md, Training schedule): all
// training morphologies collect one episode each in lockstep; then, for each morphology in turn, as
// many TD3 updates on its own buffer as steps were collected in total divided by the number of
// morphologies.
#include "rl/trainer.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "core/build_info.h"
#include "core/rng.h"
#include "morphologies/library.h"
#include "morphologies/tasks.h"
#include "policy/io/safetensors.h"
#include "rl/checkpoint.h"
#include "rl/evaluate.h"
#include "rl/run_io.h"
#include "sim/env.h"
#include "sim/vec_env.h"

namespace anymorph::rl {

namespace fs = std::filesystem;

namespace {

// "left" and "right" swapped in a body name: the planar walkers and humanoids have the same
// limbs on both sides, so a robot and its mirror image move alike.
std::string mirrored(std::string name) {
  for (std::size_t at = 0; at < name.size();) {
    if (name.compare(at, 4, "left") == 0) {
      name.replace(at, 4, "right");
      at += 5;
    } else if (name.compare(at, 5, "right") == 0) {
      name.replace(at, 5, "left");
      at += 4;
    } else {
      ++at;
    }
  }
  return name;
}

// What makes two robots the same structure for the held-out check: the family and the set of
// body names (limb lengths aside), or of their mirror images.
std::string structure_key(const morph::Morphology& m, bool mirror = false) {
  std::vector<std::string> names;
  for (const auto& b : m.bodies) names.push_back(mirror ? mirrored(b.name) : b.name);
  std::sort(names.begin(), names.end());
  std::string key = m.family;
  for (const auto& n : names) key += "/" + n;
  return key;
}

// Refuses bodies given by `flag` (added training bodies, validation bodies) that are, or share the
// structure (or its mirror image) of, a held-out body of the task: training or choosing on them
// would make the zero-shot split no longer zero-shot.
void refuse_held_out(const Td3Config& cfg, const std::vector<morph::Morphology>& bodies,
                     const std::vector<std::string>& given, const char* flag) {
  if (bodies.empty() || !cfg.morphs.empty()) return;
  for (const auto& t : morph::find_task(cfg.task).test) {
    const morph::Morphology held_out = morph::resolve_morphology(t);
    for (std::size_t i = 0; i < bodies.size(); ++i) {
      const bool same = structure_key(bodies[i]) == structure_key(held_out);
      const bool mirror = structure_key(bodies[i]) == structure_key(held_out, true);
      if (bodies[i].name != held_out.name && !same && !mirror) continue;
      std::string msg = std::string(flag) + " " + given[i] + ": ";
      msg += bodies[i].name == held_out.name ? "is "
             : same                          ? "has the structure of "
                                             : "has the mirrored structure of ";
      msg += t;
      msg += ", a held-out body of task ";
      msg += cfg.task;
      throw std::invalid_argument(msg);
    }
  }
}

}  // namespace

std::vector<morph::Morphology> training_morphologies(const Td3Config& cfg) {
  std::vector<std::string> names = cfg.morphs;
  if (names.empty()) names = morph::find_task(cfg.task).train;
  std::vector<morph::Morphology> added;
  for (const auto& n : cfg.add_morphs) added.push_back(morph::resolve_morphology(n));
  refuse_held_out(cfg, added, cfg.add_morphs, "--add-morphs");
  auto held_back = [&](const std::string& n) {
    return std::find(cfg.validation.begin(), cfg.validation.end(), n) != cfg.validation.end();
  };
  std::vector<morph::Morphology> out;
  for (const auto& n : names)
    if (!held_back(n)) out.push_back(morph::resolve_morphology(n));
  for (std::size_t i = 0; i < added.size(); ++i) {
    if (held_back(cfg.add_morphs[i])) continue;
    for (const auto& o : out)
      if (o.name == added[i].name)
        throw std::invalid_argument("--add-morphs " + cfg.add_morphs[i] + ": a body called " +
                                    o.name + " is already in the training set");
    out.push_back(std::move(added[i]));
  }
  if (out.empty())
    throw std::invalid_argument(
        names.empty() ? "no training morphologies"
                      : "--validation holds back every training morphology: none is left to train");
  return out;
}

std::vector<morph::Morphology> validation_morphologies(const Td3Config& cfg) {
  std::vector<morph::Morphology> out;
  for (const auto& n : cfg.validation) out.push_back(morph::resolve_morphology(n));
  refuse_held_out(cfg, out, cfg.validation, "--validation");
  return out;
}

bool has_test_split(const Td3Config& cfg) {
  return cfg.morphs.empty() && !morph::find_task(cfg.task).test.empty();
}

std::vector<morph::Morphology> split_morphologies(const rl::Td3Config& cfg,
                                                  const std::string& split) {
  if (split == "train") return rl::training_morphologies(cfg);
  if (split == "validation") {
    if (cfg.validation.empty())
      throw std::invalid_argument(
          "this run has no validation bodies (it was not trained with "
          "--validation)");
    return validation_morphologies(cfg);
  }
  if (split != "test")
    throw std::invalid_argument("--split must be train, validation or test, not '" + split + "'");
  if (!cfg.morphs.empty())
    throw std::invalid_argument(
        "this run trained on --morphs, not a task: it has no test split "
        "(eval --morphs names bodies to evaluate)");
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

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// Throws, naming the flag and its config.toml key, unless `ok`.
void need(bool ok, const char* flag, double value, const char* what) {
  if (ok) return;
  std::string key = flag + 2;  // "--batch-size" -> "batch_size"
  std::replace(key.begin(), key.end(), '-', '_');
  std::ostringstream os;
  os << flag << " (" << key << " in config.toml) must be " << what << ", not " << value;
  throw std::invalid_argument(os.str());
}

// Rejects a config the run cannot start with, naming the flag; returns its resolved settings.
// Each check fails on NaN; a negative lr or clip means the paper's, so those need only be finite.
ResolvedTd3 check_config(const Td3Config& cfg, const TrainOptions& opt) {
  ResolvedTd3 td3 = resolve(cfg);
  need(cfg.total_steps > 0, "--steps", double(cfg.total_steps), "positive");
  need(cfg.threads >= 1, "--threads", cfg.threads, "at least 1");
  need(cfg.batch_size >= 1, "--batch-size", cfg.batch_size, "positive");
  need(cfg.policy_freq >= 1, "--policy-freq", cfg.policy_freq, "positive");
  need(cfg.max_episode_steps >= 1, "--max-episode-steps", cfg.max_episode_steps, "positive");
  need(cfg.checkpoint_every >= 1, "--checkpoint-every", double(cfg.checkpoint_every), "positive");
  need(cfg.replay_total >= 1, "--replay-total", double(cfg.replay_total), "positive");
  need(cfg.start_steps >= 0, "--start-steps", double(cfg.start_steps), "0 or more");
  need(cfg.discount >= 0 && cfg.discount <= 1, "--discount", cfg.discount, "in [0, 1]");
  need(cfg.tau > 0 && cfg.tau <= 1, "--tau", cfg.tau, "in (0, 1]");
  need(cfg.policy_noise >= 0 && std::isfinite(cfg.policy_noise), "--policy-noise", cfg.policy_noise,
       "finite and 0 or more");
  need(cfg.noise_clip >= 0 && std::isfinite(cfg.noise_clip), "--noise-clip", cfg.noise_clip,
       "finite and 0 or more");
  need(cfg.expl_noise >= 0 && std::isfinite(cfg.expl_noise), "--expl-noise", cfg.expl_noise,
       "finite and 0 or more");
  need(std::isfinite(cfg.lr), "--lr", cfg.lr, "finite");
  need(std::isfinite(cfg.grad_clip), "--grad-clip", cfg.grad_clip, "finite");
  if (opt.out_dir.empty()) throw std::invalid_argument("--out is required");
  if (!(opt.max_minutes >= 0)) {  // NaN too
    std::ostringstream os;
    os << "--max-minutes must be 0 (no limit) or more, not " << opt.max_minutes;
    throw std::invalid_argument(os.str());
  }
  if (!cfg.validation.empty())
    need(cfg.validation_every >= 1, "--validation-every", double(cfg.validation_every), "positive");
  return td3;
}

std::vector<MorphSpec> make_specs(const sim::VecEnv& envs,
                                  const std::vector<morph::Morphology>& morphs) {
  std::vector<MorphSpec> specs;
  for (std::size_t k = 0; k < morphs.size(); ++k)
    specs.push_back(spec_of(envs.env(int(k)), morphs[k]));
  return specs;
}

std::vector<ReplayBuffer> make_buffers(int64_t capacity, const std::vector<MorphSpec>& specs) {
  std::vector<ReplayBuffer> buffers;
  for (const auto& s : specs) buffers.emplace_back(std::size_t(capacity), s.obs_dim(), s.act_dim());
  return buffers;
}

// Replay capacity per morphology: replay_total / K, never more than this run can fill.
int64_t replay_capacity(const Td3Config& cfg, int K) {
  return std::max<int64_t>(
      1, std::min(cfg.replay_total / K, cfg.total_steps / K + cfg.max_episode_steps));
}

// Where a run's validation stands: the step of its last evaluation, and its best mean return so
// far (whose actor is actor_best_val.safetensors).
struct Validation {
  int64_t last_step = 0;
  int64_t best_step = -1;  // -1: no evaluation yet
  double best_return = 0;
};

std::string validation_to_string(const Validation& v) {
  std::ostringstream os;
  os.precision(17);
  os << v.last_step << ' ' << v.best_step << ' ' << v.best_return;
  return os.str();
}
Validation validation_from_string(const std::string& s) {
  Validation v;
  std::istringstream is(s);
  if (!(is >> v.last_step >> v.best_step >> v.best_return))
    throw std::runtime_error("checkpoint: bad validation section");
  return v;
}

// What a run holds between rounds: one env, spec and replay buffer per training morphology, the
// learner and the counters.
struct Run {
  Run(const Td3Config& c, const ResolvedTd3& r, const TrainOptions& o)
      : cfg(c),
        td3(r),
        opt(o),
        morphs(training_morphologies(cfg)),
        K(int(morphs.size())),
        // The rounds seed every episode themselves (collect_round), so the runner's own seed
        // stream goes unused.
        envs(morphs, c.threads, 0, sim::EnvOptions{td3.physics, td3.observation}),
        specs(make_specs(envs, morphs)),
        buffers(make_buffers(replay_capacity(cfg, K), specs)),
        // SMP's message slots come from the training bodies; the checkpoint and the exported
        // actor record them, so held-out bodies are run with the same number.
        learner(cfg, network_spec_for(cfg, morph::max_children(morphs))),
        network_record(policy::spec_to_string(learner.spec())),
        ckpt_path(opt.out_dir + "/checkpoint.bin"),
        log_path(opt.out_dir + "/log.csv"),
        val_morphs(validation_morphologies(cfg)),
        val_path(opt.out_dir + "/validation.csv") {}

  const Td3Config cfg;
  const ResolvedTd3 td3;  // resolve(cfg)
  const TrainOptions& opt;
  const std::vector<morph::Morphology> morphs;
  const int K;
  sim::VecEnv envs;
  std::vector<MorphSpec> specs;
  std::vector<ReplayBuffer> buffers;
  Td3Learner learner;
  const std::string network_record;  // policy::spec_to_string of the learner's networks
  const std::string ckpt_path, log_path;
  Counters ctr;
  const std::vector<morph::Morphology> val_morphs;  // cfg.validation; none: no validation
  const std::string val_path;
  Validation val;
};

// Restores learner, counters and replay from out_dir/checkpoint.bin after checking that it holds
// this run, and cuts the log back to the checkpoint's step.
void resume_from_checkpoint(Run& run) {
  const Td3Config& cfg = run.cfg;
  const std::string& dir = run.opt.out_dir;
  if (!fs::exists(run.ckpt_path))
    throw std::runtime_error("cannot resume: " + run.ckpt_path + " does not exist");
  const Checkpoint ck = Checkpoint::load(run.ckpt_path);
  Td3Config saved_cfg = parse_config_toml(ck.get("config"), run.ckpt_path);
  if (saved_cfg.model != cfg.model)
    throw std::runtime_error("cannot resume " + dir + ": its checkpoint holds a " +
                             saved_cfg.model + " run, not " + cfg.model);
  if (saved_cfg.critic != cfg.critic)
    throw std::runtime_error("cannot resume " + dir + ": it trains the " + saved_cfg.critic +
                             " critic, not " + cfg.critic + " (pass --critic " + saved_cfg.critic +
                             ")");
  // Only the step budget may change on resume; anything else would be another experiment.
  saved_cfg.total_steps = cfg.total_steps;
  if (config_to_toml(saved_cfg) != config_to_toml(cfg))
    throw std::runtime_error("cannot resume " + dir +
                             ": the checkpoint was written with another configuration (see " + dir +
                             "/config.toml); only --steps may change on resume");
  // Compared as parsed specs, so that a record from before a field existed reads as its default.
  if (ck.has("network") && policy::spec_to_string(policy::spec_from_string(
                               ck.get("network"), dir)) != run.network_record)
    throw std::runtime_error("cannot resume " + dir +
                             ": the checkpoint's network differs from this run's:\n" +
                             ck.get("network") + "versus\n" + run.network_record);
  run.ctr = counters_from_string(ck.get("counters"));
  run.learner.deserialize(ck.get("learner"));
  // A run resumed with a larger --steps keeps the buffers it was started with (their size
  // follows the step budget, which may change on resume).
  if (ck.has("replay_capacity")) {
    run.buffers.clear();
    run.buffers = make_buffers(std::stoll(ck.get("replay_capacity")), run.specs);
  }
  if (ck.has("replay.0")) {
    for (int k = 0; k < run.K; ++k) {
      std::istringstream is(ck.get("replay." + std::to_string(k)), std::ios::binary);
      run.buffers[k].read(is);
    }
  } else if (cfg.save_replay) {
    throw std::runtime_error("checkpoint " + run.ckpt_path + " has no replay buffers");
  }
  if (ck.has("validation")) run.val = validation_from_string(ck.get("validation"));
  truncate_log(run.log_path, run.ctr.env_steps);
  truncate_log(run.val_path, run.ctr.env_steps);
}

// Appends this invocation to the run's sessions.csv: the step it starts from, the commit of the
// binary and the UTC time, so each part of a run names the binary that can reproduce it.
void record_session(const std::string& path, int64_t start_step) {
  const bool fresh = !fs::exists(path);
  std::ofstream f(path, std::ios::app);
  if (!f) throw std::runtime_error("cannot write " + path);
  const std::time_t now = std::time(nullptr);
  char when[32];
  std::strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
  if (fresh) f << "start_step,commit,started_utc\n";
  f << start_step << ',' << core::source_commit() << ',' << when << '\n';
  if (!f) throw std::runtime_error("cannot write " + path);
}

// Creates or resumes the run directory and writes its config files.
void open_run_dir(Run& run) {
  fs::create_directories(run.opt.out_dir);
  if (run.opt.resume)
    resume_from_checkpoint(run);
  else if (fs::exists(run.ckpt_path))
    throw std::runtime_error(run.opt.out_dir +
                             " already holds a run (checkpoint.bin): pass --resume "
                             "to continue it, or choose another --out");
  write_text_file(run.opt.out_dir + "/config.toml", config_to_toml(run.cfg));
  write_text_file(run.opt.out_dir + "/config.json", config_to_json(run.cfg));
  record_session(run.opt.out_dir + "/sessions.csv", run.ctr.env_steps);
}

void save_checkpoint(const Run& run) {
  Checkpoint ck;
  ck.put("config", config_to_toml(run.cfg));
  ck.put("network", run.network_record);
  ck.put("replay_capacity", std::to_string(run.buffers[0].capacity()));
  ck.put("counters", counters_to_string(run.ctr));
  if (!run.val_morphs.empty()) ck.put("validation", validation_to_string(run.val));
  ck.put("learner", run.learner.serialize());
  if (run.cfg.save_replay)
    for (int k = 0; k < run.K; ++k) {
      std::ostringstream os(std::ios::binary);
      run.buffers[k].write(os);
      ck.put("replay." + std::to_string(k), os.str());
    }
  ck.save(run.ckpt_path);
  save_actor(run.opt.out_dir, run.learner.actor(), run.morphs);
  if (run.opt.on_checkpoint) run.opt.on_checkpoint(run.ctr.env_steps);
}

// Per-env collection state, reused every round.
struct Lockstep {
  explicit Lockstep(Run& run)
      : ws(run.K),
        obs_f(run.K),
        act_f(run.K),
        action(run.K),
        prev_obs(run.K),
        result(run.K),
        ep_return(run.K),
        ep_len(run.K),
        active(run.K) {
    for (auto& w : ws) w = run.learner.actor().make_workspace();
  }
  std::vector<std::unique_ptr<policy::NetWorkspace>> ws;
  std::vector<std::vector<float>> obs_f, act_f;
  std::vector<std::vector<double>> action, prev_obs;
  std::vector<sim::StepResult> result;
  std::vector<double> ep_return;  // of this round's episode
  std::vector<int> ep_len;
  std::vector<char> active;  // episode still running
};

// Env k's next action: uniform random in the warm-up, else the actor's plus Gaussian noise.
void choose_action(Run& run, Lockstep& ls, int k, bool random_phase) {
  const Td3Config& cfg = run.cfg;
  const int A = run.specs[k].act_dim();
  // Each env's noise comes from its own stream of (round, step): thread-count independent.
  core::Rng rng(
      mix_seed(cfg.seed, 2, uint64_t(run.ctr.rounds), uint64_t(k) << 20 | uint64_t(ls.ep_len[k])));
  ls.action[k].resize(A);
  ls.prev_obs[k] = run.envs.obs(k);
  if (random_phase) {
    for (int j = 0; j < A; ++j) ls.action[k][j] = rng.uniform(-1.0, 1.0);
    return;
  }
  ls.obs_f[k].resize(run.specs[k].obs_dim());
  run.envs.observation_f32(k, ls.obs_f[k]);
  ls.act_f[k].resize(A);
  run.learner.actor().forward(*ls.ws[k], run.specs[k].inputs(ls.obs_f[k].data(), nullptr, 1),
                              ls.act_f[k].data());
  for (int j = 0; j < A; ++j)
    ls.action[k][j] = std::clamp(double(ls.act_f[k][j]) + cfg.expl_noise * rng.normal(), -1.0, 1.0);
}

// Env k's step into k's buffer; returns whether k's episode goes on.
bool record_step(Run& run, Lockstep& ls, int k, bool last_step) {
  const sim::StepResult& r = ls.result[k];
  ls.ep_return[k] += r.reward;
  ++ls.ep_len[k];
  // A NaN never reaches the buffer: a non-finite step ends the episode unrecorded.
  if (!r.nonfinite) run.buffers[k].add(ls.prev_obs[k], ls.action[k], r.reward, r.obs, r.terminated);
  return !(r.terminated || r.truncated || ls.ep_len[k] >= run.cfg.max_episode_steps || last_step);
}

// One episode per morphology, all in lockstep; returns the steps taken.
int64_t collect_round(Run& run, Lockstep& ls) {
  const Td3Config& cfg = run.cfg;
  const int K = run.K;
  for (int k = 0; k < K; ++k) {
    run.envs.start(k, mix_seed(cfg.seed, 1, uint64_t(run.ctr.rounds), uint64_t(k)));
    ls.ep_return[k] = 0;
    ls.ep_len[k] = 0;
    ls.active[k] = 1;
  }
  int64_t round_steps = 0;
  std::vector<int> running(K);
  for (int k = 0; k < K; ++k) running[k] = k;
  while (!running.empty()) {
    const int n = int(running.size());
    const bool random_phase = run.ctr.env_steps + round_steps < cfg.start_steps;
    // Out of budget: every running episode is cut short here (a truncation, not terminal).
    const bool last_step = run.ctr.env_steps + round_steps + n >= cfg.total_steps;
#pragma omp parallel for schedule(dynamic, 1) num_threads(cfg.threads)
    for (int i = 0; i < n; ++i) choose_action(run, ls, running[i], random_phase);
    run.envs.step_some(running, ls.action, ls.result);
    for (int k : running) ls.active[k] = record_step(run, ls, k, last_step);
    round_steps += n;
    running.clear();
    for (int k = 0; k < K; ++k)
      if (ls.active[k]) running.push_back(k);
  }
  return round_steps;
}

// round_steps / K updates on each morphology's buffer, in the configured order.
UpdateStats learn_round(Run& run, int64_t round_steps) {
  UpdateStats stats;
  const int64_t per = round_steps / run.K;
  if (run.td3.update_order == UpdateOrder::interleaved)
    run.learner.train_interleaved(run.specs, run.buffers, per, stats);
  else
    for (int k = 0; k < run.K; ++k) run.learner.train(run.specs[k], run.buffers[k], per, stats);
  return stats;
}

// This session's start: rates and the time limit count from here.
struct Session {
  Clock::time_point start;
  double wall_before;    // the run's wall time before this session
  int64_t steps_before;  // the run's env steps before this session
};

// Writes the round's row of log.csv; a non-finite critic loss stops the run.
LogRow log_round(CsvLog& log, const Run& run, const Lockstep& ls, const UpdateStats& stats,
                 int64_t round_steps, double collect_s, double learn_s) {
  LogRow row;
  row.step = run.ctr.env_steps;
  row.returns = ls.ep_return;
  row.lengths.assign(ls.ep_len.begin(), ls.ep_len.end());
  row.critic_loss = stats.critic_updates ? stats.critic_loss / stats.critic_updates : NAN;
  row.actor_loss = stats.actor_updates ? stats.actor_loss / stats.actor_updates : NAN;
  row.q_mean = stats.critic_updates ? stats.q_mean / stats.critic_updates : NAN;
  row.env_steps_per_s = round_steps / std::max(collect_s, 1e-9);
  row.updates_per_s = stats.critic_updates / std::max(learn_s, 1e-9);
  row.wall_s = run.ctr.wall_s;
  log.write(row);
  if (!std::isfinite(row.critic_loss) && stats.critic_updates > 0)
    throw std::runtime_error("training diverged: non-finite critic loss at step " +
                             std::to_string(run.ctr.env_steps));
  return row;
}

void print_header(const Td3Config& cfg, const ResolvedTd3& td3) {
  std::fprintf(stderr, "[train] model %s (preset %s): lr %g, gradient clip %s\n", cfg.model.c_str(),
               cfg.preset.c_str(), td3.lr,
               td3.grad_clip > 0 ? std::to_string(td3.grad_clip).c_str() : "none");
}

void print_progress(const Run& run, const Session& session, const Lockstep& ls, const LogRow& row) {
  const Counters& ctr = run.ctr;
  const int64_t total = run.cfg.total_steps;
  double mean_ret = 0;
  for (double r : ls.ep_return) mean_ret += r / run.K;
  const double rate = double(ctr.env_steps - session.steps_before) /
                      std::max(1e-9, ctr.wall_s - session.wall_before);
  std::fprintf(stderr,
               "[train] step %lld/%lld (%.1f%%) | %.0f env steps/s | %.1f updates/s | ETA %s | "
               "mean return %.1f\n",
               (long long)ctr.env_steps, (long long)total,
               100.0 * double(ctr.env_steps) / double(total), rate, row.updates_per_s,
               fmt_duration((total - ctr.env_steps) / rate).c_str(), mean_ret);
}

// Every validation_every steps and at the end of the budget: the actor's deterministic episodes
// on the validation bodies, as evaluations run them, a row of validation.csv and, when its mean
// return is the best so far, actor_best_val.safetensors. The episodes use their own seeds, so
// validating changes nothing in the training run.
void validate(Run& run) {
  const Td3Config& cfg = run.cfg;
  Validation& val = run.val;
  if (run.val_morphs.empty()) return;
  if (run.ctr.env_steps - val.last_step < cfg.validation_every &&
      run.ctr.env_steps < cfg.total_steps)
    return;
  val.last_step = run.ctr.env_steps;
  EvalOptions eo;
  eo.threads = cfg.threads;
  eo.physics = run.td3.physics;
  const EvalResult r = evaluate(&run.learner.actor(), run.val_morphs, eo);
  const bool best = val.best_step < 0 || r.overall.mean > val.best_return;
  if (best) {
    val.best_step = run.ctr.env_steps;
    val.best_return = r.overall.mean;
    save_actor_file(run.opt.out_dir + "/actor_best_val.safetensors", run.learner.actor());
  }
  std::ostringstream row;
  row.precision(9);
  if (!fs::exists(run.val_path)) {
    row << "step";
    for (const auto& m : r.morphs) row << ",return/" << m.name;
    row << ",mean_return,best\n";
  }
  row << run.ctr.env_steps;
  for (const auto& m : r.morphs) row << ',' << m.ret.mean;
  row << ',' << r.overall.mean << ',' << (best ? 1 : 0) << '\n';
  std::ofstream(run.val_path, std::ios::app) << row.str();
  if (!run.opt.quiet)
    std::fprintf(stderr, "[train] validation at step %lld: %.1f (best %.1f at step %lld)\n",
                 (long long)run.ctr.env_steps, r.overall.mean, val.best_return,
                 (long long)val.best_step);
}

// Checkpoints every checkpoint_every steps, at the end and when out of time; returns whether the
// time limit stops the run here.
bool checkpoint_and_check_time(Run& run, const Session& session) {
  const TrainOptions& opt = run.opt;
  Counters& ctr = run.ctr;
  const bool out_of_time =
      opt.max_minutes > 0 && (ctr.wall_s - session.wall_before) >= 60.0 * opt.max_minutes;
  if (ctr.env_steps - ctr.last_checkpoint >= run.cfg.checkpoint_every ||
      ctr.env_steps >= run.cfg.total_steps || out_of_time) {
    ctr.last_checkpoint = ctr.env_steps;
    save_checkpoint(run);
  }
  if (out_of_time && !opt.quiet)
    std::fprintf(stderr,
                 "[train] time limit of %.1f min reached at step %lld; resume with "
                 "--resume to continue\n",
                 opt.max_minutes, (long long)ctr.env_steps);
  return out_of_time;
}

}  // namespace

TrainSummary train(const Td3Config& cfg, const TrainOptions& opt) {
  const ResolvedTd3 td3 = check_config(cfg, opt);
  omp_set_num_threads(cfg.threads);
  // The run's records name the critic it trains, not "auto", whose meaning is a default.
  Td3Config recorded = cfg;
  recorded.critic = td3.critic_family;
  Run run(recorded, td3, opt);
  open_run_dir(run);
  // A new run's validation record starts empty, whatever an unfinished start left behind.
  if (!opt.resume) {
    fs::remove(run.val_path);
    fs::remove(opt.out_dir + "/actor_best_val.safetensors");
  }
  CsvLog log(run.log_path, run.specs, opt.resume);
  Lockstep ls(run);
  if (!opt.quiet) print_header(cfg, td3);

  TrainSummary summary;
  const Session session{Clock::now(), run.ctr.wall_s, run.ctr.env_steps};
  while (run.ctr.env_steps < cfg.total_steps) {
    const auto t_round = Clock::now();
    const int64_t round_steps = collect_round(run, ls);
    run.ctr.env_steps += round_steps;
    ++run.ctr.rounds;
    const double collect_s = seconds_since(t_round);

    const auto t_learn = Clock::now();
    const UpdateStats stats = learn_round(run, round_steps);
    run.ctr.updates += stats.critic_updates;
    const double learn_s = seconds_since(t_learn);

    run.ctr.wall_s = session.wall_before + seconds_since(session.start);
    const LogRow row = log_round(log, run, ls, stats, round_steps, collect_s, learn_s);
    if (!opt.quiet) print_progress(run, session, ls, row);
    summary.last_returns = ls.ep_return;
    validate(run);
    if (checkpoint_and_check_time(run, session)) break;
  }
  summary.env_steps = run.ctr.env_steps;
  summary.updates = run.ctr.updates;
  summary.rounds = run.ctr.rounds;
  return summary;
}

}  // namespace anymorph::rl
