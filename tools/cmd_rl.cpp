// anymorph train / eval / act: the training run, zero-shot evaluation and inference on any body.
#include <omp.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <type_traits>

#include "commands.h"
#include "core/build_info.h"
#include "morphologies/library.h"
#include "morphologies/tasks.h"
#include "policy/io/safetensors.h"
#include "policy/models/families.h"
#include "rl/critic_probe.h"
#include "rl/evaluate.h"
#include "rl/reproduce.h"
#include "rl/run_io.h"
#include "rl/trainer.h"

namespace anymorph::tools {

namespace {

// Hyperparameter flags generated from Td3Config's field list; a flag given on the command line
// overrides the config file, which overrides the defaults.
struct ConfigFlags {
  std::map<std::string, CLI::Option*> opts;
  std::string config_file;

  void add(CLI::App& cmd) {
    rl::Td3Config defaults;
    rl::visit_fields(defaults, [&](const char* name, const auto& v, const char* help) {
      using T = std::decay_t<decltype(v)>;
      std::string h = help;
      if constexpr (std::is_same_v<T, std::vector<std::string>>) {
        opts[name] = add_list_flag(cmd, name, h);
      } else {
        std::ostringstream d;
        d << std::boolalpha << v;
        opts[name] = cmd.add_option(flag_name(name))->description(h + " (default " + d.str() + ")");
      }
    });
    cmd.add_option("--config", config_file,
                   "read hyperparameters from a key = value file "
                   "(a run's config.toml; a file without 'observation' predates it and means "
                   "benchmark); flags given here override it")
        ->check(CLI::ExistingFile);
  }

  rl::Td3Config resolve() const {
    rl::Td3Config cfg;
    if (!config_file.empty()) {
      std::ifstream f(config_file);
      std::stringstream ss;
      ss << f.rdbuf();
      cfg = rl::parse_config_toml(ss.str(), config_file);
    }
    rl::visit_fields(cfg, [&](const char* name, auto& v, const char*) {
      using T = std::decay_t<decltype(v)>;
      const CLI::Option* o = opts.at(name);
      if (o->count() > 0) v = o->as<T>();
    });
    return cfg;
  }
};

// anymorph train: a TD3 run, resumable, with every Td3Config field as a flag.
void add_train_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand(
      "train", "Train a policy (--model anymorph, amorpheus or smp) with TD3 on many bodies");
  auto flags = std::make_shared<ConfigFlags>();
  auto out = std::make_shared<std::string>();
  auto resume = std::make_shared<bool>(false);
  auto quiet = std::make_shared<bool>(false);
  auto max_minutes = std::make_shared<double>(0);
  flags->add(*cmd);
  cmd->add_option("--out", *out, "run directory (runs/NAME)")->required();
  cmd->add_flag("--resume", *resume, "continue the run in --out from its last checkpoint");
  cmd->add_flag("--quiet", *quiet, "no progress line");
  cmd->add_option("--max-minutes", *max_minutes,
                  "stop with a checkpoint after the first round past this wall time (0: no "
                  "limit)");
  cmd->callback([=]() {
    rl::Td3Config cfg = flags->resolve();
    if (*resume && !flags->config_file.empty())
      throw std::invalid_argument("--resume reads the run's own config; drop --config");
    if (*resume) {
      // The run's saved configuration, with a new step budget if one is given.
      rl::Td3Config saved = rl::read_run_config(*out);
      if (flags->opts.at("steps")->count() > 0) saved.total_steps = cfg.total_steps;
      if (flags->opts.at("model")->count() > 0 && cfg.model != saved.model)
        throw std::invalid_argument("cannot resume " + *out + " as --model " + cfg.model +
                                    ": it is a " + saved.model + " run");
      cfg = saved;
    }
    rl::TrainOptions opt;
    opt.out_dir = *out;
    opt.resume = *resume;
    opt.quiet = *quiet;
    opt.max_minutes = *max_minutes;
    const auto s = rl::train(cfg, opt);
    std::printf("trained %lld environment steps, %lld updates, %lld rounds -> %s\n",
                (long long)s.env_steps, (long long)s.updates, (long long)s.rounds, out->c_str());
  });
}

// anymorph eval: deterministic episodes of a run or exported weights, beside random and zero.
struct EvalArgs {
  std::string run, weights, task, split = "test", policy = "actor", out, physics;
  std::vector<std::string> morphs;
  int episodes = 10, threads = 2, max_episode_steps = rl::kBenchmarkEpisodeSteps;
  bool json = false;
  uint64_t seed = 1'000'003;
};

// The bodies to evaluate: an explicit list, the run's split, or a task's split.
std::vector<morph::Morphology> eval_bodies(const EvalArgs& a) {
  std::vector<morph::Morphology> morphs;
  if (!a.morphs.empty()) {
    for (const auto& m : a.morphs) morphs.push_back(morph::resolve_morphology(m));
  } else {
    rl::Td3Config cfg;
    if (!a.run.empty()) {
      cfg = rl::read_run_config(a.run);
    } else if (a.task.empty()) {
      throw std::invalid_argument("eval --weights needs --task T (with --split) or --morphs");
    } else {
      cfg.task = a.task;
    }
    morphs = rl::split_morphologies(cfg, a.split);
  }
  return morphs;
}

// eval: every asked-for policy on the bodies, each written beside the run (or to --out), then one
// table or JSON.
void run_eval(const EvalArgs& a) {
  if (a.run.empty() && a.weights.empty())
    throw std::invalid_argument("eval needs --run DIR or --weights FILE");
  const sim::Physics physics = rl::choose_physics(a.physics, a.run);
  const sim::Physics run_physics = a.run.empty() ? physics : rl::choose_physics("", a.run);
  omp_set_num_threads(a.threads);
  const std::vector<morph::Morphology> morphs = eval_bodies(a);
  std::unique_ptr<policy::Network<float>> actor;
  const bool need_actor = a.policy == "actor" || a.policy == "all";
  if (need_actor && !a.run.empty()) actor = rl::load_policy(a.run);
  if (need_actor && !a.weights.empty()) actor = rl::load_actor_weights(a.weights);
  const std::vector<std::string> policies =
      a.policy == "all" ? std::vector<std::string>{"actor", "random", "zero"}
                        : std::vector<std::string>{a.policy};
  std::vector<rl::EvalResult> results;
  std::string policies_json, summary_json;
  for (const std::string& pol : policies) {
    rl::EvalOptions opt;
    opt.policy = pol;
    opt.episodes = a.episodes;
    opt.seed = a.seed;
    opt.threads = a.threads;
    opt.max_episode_steps = a.max_episode_steps;
    opt.physics = physics;
    rl::EvalResult r = rl::evaluate(pol == "actor" ? actor.get() : nullptr, morphs, opt);
    r.split = a.morphs.empty() ? a.split : "morphs";
    const std::string json = rl::eval_json(r);
    // A run's own record (what `anymorph experiment` and `anymorph plot` read) is written only
    // when no --out names another place, so that a one-off evaluation never replaces it.
    if (!a.run.empty() && a.morphs.empty() && a.out.empty())
      rl::write_text_file(a.run + "/" + rl::eval_file_name(a.split, pol, run_physics, physics),
                          json + "\n");
    char buf[128];
    std::snprintf(buf, sizeof buf, "\"%s\":{\"mean\":%.6g,\"ci95\":%.6g}", pol.c_str(),
                  r.episodes.mean, r.episodes.half_width);
    const char* sep = results.empty() ? "" : ",";
    policies_json.append(sep).append("\"" + pol + "\":").append(json);
    summary_json.append(sep).append(buf);
    results.push_back(std::move(r));
  }
  // --policy all: also the mean over every episode of every body, with its 95% CI.
  const std::string json = a.policy == "all" ? "{\"policies\":{" + policies_json +
                                                   "},\"summary\":{" + summary_json + "}}"
                                             : rl::eval_json(results[0]);
  if (!a.out.empty()) rl::write_text_file(a.out, json + "\n");
  const std::string source = a.run.empty() ? a.weights : a.run;
  if (a.json) {
    std::printf("%s\n", json.c_str());
  } else if (a.policy != "all") {
    std::printf("%s split, %s policy, %d episodes each on %s (%s)\n%s", results[0].split.c_str(),
                a.policy.c_str(), a.episodes, sim::physics_name(physics), source.c_str(),
                rl::eval_table(results[0]).c_str());
  } else {
    std::printf("%s split, %d episodes of up to %d steps per body on %s (%s)\n%s",
                results[0].split.c_str(), a.episodes, a.max_episode_steps,
                sim::physics_name(physics), source.c_str(),
                rl::side_by_side_table(results).c_str());
  }
}

void add_eval_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand(
      "eval",
      "Evaluate a run or exported weights: deterministic episodes, mean return and 95% CI per "
      "morphology; --policy all puts the actor beside the random and zero policies");
  auto a = std::make_shared<EvalArgs>();
  auto* run_opt = cmd->add_option("--run", a->run, "run directory");
  auto* w_opt = cmd->add_option("--weights", a->weights,
                                "actor safetensors (any family) instead of a run; the bodies "
                                "come from --task and --split, or --morphs");
  run_opt->excludes(w_opt);
  cmd->add_option("--task", a->task, "with --weights: the task whose split is evaluated");
  cmd->add_option("--morphs", a->morphs, "bodies to evaluate (names or MJCF paths)")
      ->delimiter(',');
  cmd->add_option("--split", a->split,
                  "train, validation (a run's --validation bodies) or test (held-out, zero-shot)")
      ->capture_default_str();
  cmd->add_option("--episodes", a->episodes, "episodes per morphology")->capture_default_str();
  cmd->add_option("--policy", a->policy,
                  "actor, a random or zero baseline, or all three side by side")
      ->capture_default_str()
      ->check(CLI::IsMember({"actor", "random", "zero", "all"}));
  cmd->add_option("--threads", a->threads, "threads")->capture_default_str();
  cmd->add_option("--seed", a->seed, "episode seed base")->capture_default_str();
  cmd->add_option("--max-episode-steps", a->max_episode_steps,
                  "episode time limit (the benchmark's, whatever the run trained with)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1'000'000'000));  // not PositiveNumber, whose message prints DBL_MAX
  cmd->add_flag("--json", a->json, "print JSON instead of the table");
  cmd->add_option("--out", a->out,
                  "write the JSON to this file instead of beside the run (the run's own "
                  "eval_<split>_<policy>.json records are then left as they are)");
  add_physics_option(cmd, a->physics,
                     "default: the run's; another one is a cross-physics zero-shot test");
  cmd->callback([a]() { run_eval(*a); });
}

// anymorph probe critic: the critic's dQ/da against finite differences of Q.
void add_probe_command(CLI::App& app) {
  CLI::App* probe = app.add_subcommand("probe", "Diagnostics of a trained run");
  probe->require_subcommand(1);
  CLI::App* cmd = probe->add_subcommand(
      "critic", "Does the critic's dQ/da agree with finite differences of Q along the action?");
  struct Args {
    std::string run;
    rl::CriticProbeOptions opt;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--run", a->run, "run directory (with checkpoint.bin)")->required();
  cmd->add_option("--states", a->opt.states, "states per training morphology")
      ->capture_default_str();
  cmd->add_option("--steps", a->opt.steps, "finite-difference step sizes")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--seed", a->opt.seed, "rollout seed")->capture_default_str();
  cmd->add_option("--threads", a->opt.threads, "threads")->capture_default_str();
  cmd->add_flag("--json", a->json, "print JSON instead of the table");
  cmd->callback([a]() {
    const rl::CriticProbeResult r = rl::probe_critic(a->run, a->opt);
    const std::string json = rl::critic_probe_json(r);
    rl::write_text_file(a->run + "/critic_probe.json", json + "\n");
    std::printf("%s", a->json ? (json + "\n").c_str() : rl::critic_probe_table(r).c_str());
  });
}

// anymorph act: exported actor weights on any morphology.
void add_act_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand(
      "act", "Run exported actor weights (safetensors) on any morphology, name or MJCF path");
  struct Args {
    std::string weights, run, morph, physics;
    int episodes = 1, threads = 2;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  auto* w = cmd->add_option("--weights", a->weights, "actor.safetensors (PyTorch names)");
  auto* r = cmd->add_option("--run", a->run, "run directory (uses its actor.safetensors)");
  w->excludes(r);
  cmd->add_option("--morph", a->morph, "morphology name or MJCF path")->required();
  cmd->add_option("--episodes", a->episodes, "deterministic episodes")->capture_default_str();
  cmd->add_option("--threads", a->threads, "threads")->capture_default_str();
  cmd->add_flag("--json", a->json, "print JSON");
  add_physics_option(cmd, a->physics, "default: the run's, else bullet");
  cmd->callback([a]() {
    if (a->weights.empty() && a->run.empty())
      throw std::invalid_argument("act needs --weights FILE or --run DIR");
    omp_set_num_threads(a->threads);
    const std::unique_ptr<policy::Network<float>> actor =
        a->run.empty() ? rl::load_actor_weights(a->weights) : rl::load_policy(a->run);
    rl::EvalOptions opt;
    opt.episodes = a->episodes;
    opt.threads = a->threads;
    opt.physics = rl::choose_physics(a->physics, a->run);
    rl::EvalResult res = rl::evaluate(actor.get(), {morph::resolve_morphology(a->morph)}, opt);
    res.split = "act";
    if (a->json)
      std::printf("%s\n", rl::eval_json(res).c_str());
    else
      std::printf("%s", rl::eval_table(res).c_str());
  });
}

// Which builds a departure points at: floats change in their last bits between builds, so a run is
// reproduced by the build that trained it (sessions.csv) and usually by no other.
std::string which_builds(const std::string& run, const std::string& against) {
  auto join = [](const std::vector<std::string>& ids) {
    std::string s;
    for (const std::string& id : ids) s += (s.empty() ? "" : ", ") + id;
    return s;
  };
  const std::vector<std::string> made = rl::read_builds(run + "/sessions.csv");
  const std::vector<std::string> again =
      against.empty() ? std::vector<std::string>{rl::short_build_id(core::source_commit())}
                      : rl::read_builds(against + "/sessions.csv");
  const std::string rerun_by = against.empty() ? "this build" : "the rerun's build";
  if (made.empty()) return "the run does not record the build that trained it (no sessions.csv)";
  if (again.empty()) return "the run was trained by build " + join(made);
  if (made == again)
    return rerun_by + " (" + join(again) +
           ") trained the run too: its log or config changed, or it ran on another CPU (a native "
           "build's floats depend on the CPU)";
  return "the run was trained by build " + join(made) + " and " + rerun_by + " is " + join(again) +
         ": a run is reproduced by the build that made it";
}

// anymorph reproduce: does this build give a run's log again? Trains its config for the first
// steps (or takes a rerun made elsewhere) and compares log.csv row for row, timings aside; a
// departure is a non-zero exit.
void add_reproduce_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand(
      "reproduce",
      "Train a run's config.toml again for its first steps and check that log.csv comes out "
      "the same, row for row (timings aside)");
  struct Args {
    std::string run, out, against;
    int64_t steps = 0;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--run", a->run, "run directory (config.toml and log.csv)")->required();
  auto* steps = cmd->add_option("--steps", a->steps,
                                "environment steps to train again, at most the run's (default: "
                                "the rows of its first " +
                                    std::to_string(rl::kReproduceSteps) +
                                    " steps, and its first row at least)")
                    ->check(CLI::Range(int64_t(1), int64_t(1'000'000'000'000)));
  auto* out = cmd->add_option(
      "--out", a->out, "keep the rerun in this new directory (default: a temporary one, removed)");
  cmd->add_option("--against", a->against,
                  "compare with a rerun made already, by any build (`anymorph train --config "
                  "RUN/config.toml --steps N --out DIR`), instead of training one")
      ->excludes(steps)
      ->excludes(out);
  cmd->callback([a]() {
    const rl::LogMatch m = a->against.empty() ? rl::reproduce_run(a->run, a->steps, a->out)
                                              : rl::compare_runs(a->run, a->against);
    if (m.departs_at > 0)
      throw std::runtime_error(
          "the rerun does not reproduce " + a->run + ": log.csv departs at row " +
          std::to_string(m.departs_at) + " of " + std::to_string(m.rows_compared) + " (step " +
          std::to_string(m.step) + "), " + m.column + " " + m.rerun_value + " against the run's " +
          m.run_value + "; " + which_builds(a->run, a->against));
    std::printf(
        "reproduced %s: log.csv agrees in all %d rows compared, up to step %lld "
        "(timings aside)\n",
        a->run.c_str(), m.rows_compared, (long long)m.last_step);
  });
}

}  // namespace

void add_rl_commands(CLI::App& app) {
  add_train_command(app);
  add_eval_command(app);
  add_probe_command(app);
  add_act_command(app);
  add_reproduce_command(app);
}

}  // namespace anymorph::tools
