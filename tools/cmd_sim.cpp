// `anymorph sim run`: roll out a zero or random policy and report episodes.
// `anymorph sim compare`: Bullet against MuJoCo, body by body.
// `anymorph bench sim`: environment steps per second, one thread, per morphology.
#include <chrono>
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "commands.h"
#include "core/rng.h"
#include "morphologies/library.h"
#include "rl/physics_compare.h"
#include "sim/env.h"
#include "sim/vec_env.h"

namespace anymorph::tools {
namespace {

// Uniform actions in [-1, 1]: the same stream on every platform.
struct UniformActions {
  core::Rng rng;
  explicit UniformActions(uint64_t seed) : rng(seed) {}
  void fill(std::vector<double>& a) {
    for (double& x : a) x = rng.symmetric(1);
  }
};

struct RunOptions {
  std::string morph;
  long steps = 1000;
  std::string policy = "zero";
  uint64_t seed = 0;
  std::string physics = "bullet";
};

void sim_run(const RunOptions& o) {
  if (o.steps < 1)
    throw std::invalid_argument("--steps must be >= 1, got " + std::to_string(o.steps));
  // Episodes are seeded seed, seed + 1, ... here, so the runner's own seed goes unused.
  sim::VecEnv envs({morph::resolve_morphology(o.morph)}, 1, 0, {sim::parse_physics(o.physics)});
  const sim::Env& env = envs.env(0);
  const sim::Model& md = env.model();
  std::printf("morph %s (%s) on %s: obs %d, act %d, dt %g s (timestep %g x %d), limits: %s\n",
              md.name.c_str(), md.family.c_str(), o.physics.c_str(), env.obs_size(), env.act_size(),
              md.rules.dt(), md.rules.timestep, md.rules.frame_skip,
              md.rules.limits_source.c_str());
  UniformActions policy(o.seed);
  std::vector<std::vector<double>> actions(1, std::vector<double>(env.act_size(), 0.0));
  std::vector<double>& a = actions[0];
  std::vector<sim::StepResult> results(1);
  const sim::StepResult& r = results[0];
  const int only[] = {0};
  uint64_t episode = 0;
  envs.start(0, o.seed);
  double ret = 0, sum_ret = 0, sum_len = 0;
  int len = 0, finished = 0;
  for (long i = 0; i < o.steps; ++i) {
    if (o.policy == "random") policy.fill(a);
    envs.step_some(only, actions, results);
    ret += r.reward;
    ++len;
    if (r.terminated || r.truncated) {
      std::printf("episode %llu: return %.3f, length %d, %s: %s\n",
                  static_cast<unsigned long long>(episode), ret, len,
                  r.terminated ? "terminated" : "truncated", r.reason.c_str());
      sum_ret += ret;
      sum_len += len;
      ++finished;
      ret = 0;
      len = 0;
      envs.start(0, o.seed + ++episode);
    }
  }
  if (len > 0)
    std::printf("episode %llu: return %.3f, length %d, unfinished at the step limit\n",
                static_cast<unsigned long long>(episode), ret, len);
  if (finished > 0)
    std::printf("finished episodes: %d, mean return %.3f, mean length %.1f\n", finished,
                sum_ret / finished, sum_len / finished);
}

struct BenchOptions {
  std::string morph;
  bool all = false;
  long steps = 4000;
  bool json = false;
  std::string physics = "bullet";
};

void bench_sim(const BenchOptions& o) {
  if (o.steps < 1)
    throw std::invalid_argument("--steps must be >= 1, got " + std::to_string(o.steps));
  if (o.all && !o.morph.empty()) throw std::invalid_argument("give --morph or --all, not both");
  std::vector<std::string> names;
  if (o.all)
    names = morph::benchmark_names();
  else if (!o.morph.empty())
    names = {o.morph};
  else
    names = morph::template_names();
  if (!o.json)
    std::printf("%-28s %10s %14s %16s\n", "morph", "timestep", "env_steps/s", "physics_steps/s");
  for (const std::string& name : names) {
    // The rollout path training uses, one env on one thread, resetting itself.
    sim::VecEnv envs({morph::resolve_morphology(name)}, 1, 0, {sim::parse_physics(o.physics)});
    const sim::Env& env = envs.env(0);
    UniformActions policy(1);
    std::vector<std::vector<double>> actions(1, std::vector<double>(env.act_size()));
    std::vector<sim::StepResult> results;
    // Warm-up: first contacts and allocations are not what a long run pays per step.
    for (int i = 0; i < 50; ++i) {
      policy.fill(actions[0]);
      envs.step(actions, results);
    }
    const auto t0 = std::chrono::steady_clock::now();
    for (long i = 0; i < o.steps; ++i) {
      policy.fill(actions[0]);
      envs.step(actions, results);
    }
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double eps = o.steps / s;
    const double pps = eps * env.model().rules.frame_skip;
    if (o.json)
      std::printf(
          "{\"morph\":\"%s\",\"family\":\"%s\",\"env_steps_per_s\":%.1f,"
          "\"physics_steps_per_s\":%.1f,\"timestep\":%g,\"frame_skip\":%d,\"steps\":%ld,"
          "\"threads\":1,\"physics\":\"%s\"}\n",
          env.name().c_str(), env.model().family.c_str(), eps, pps, env.model().rules.timestep,
          env.model().rules.frame_skip, o.steps, o.physics.c_str());
    else
      std::printf("%-28s %10g %14.0f %16.0f\n", env.name().c_str(), env.model().rules.timestep, eps,
                  pps);
    std::fflush(stdout);
  }
}

struct CompareOptions {
  std::string morph;
  std::string policy = "both";
  rl::PhysicsCompareOptions cmp;
  bool json = false;
  std::string out;
};

void sim_compare(const CompareOptions& o) {
  std::vector<morph::Morphology> morphs;
  if (o.morph == "all")
    for (const std::string& n : morph::benchmark_names())
      morphs.push_back(morph::make_benchmark(n));
  else
    morphs.push_back(morph::resolve_morphology(o.morph));
  rl::PhysicsCompareOptions cmp = o.cmp;
  if (o.policy != "both") cmp.policies = {o.policy};
  const std::vector<rl::BodyCompare> rows = rl::compare_physics(morphs, cmp);
  const std::string json = rl::compare_json(rows, cmp);
  if (!o.out.empty()) {
    std::FILE* f = std::fopen(o.out.c_str(), "w");
    if (!f) throw std::runtime_error("cannot write '" + o.out + "'");
    std::fprintf(f, "%s\n", json.c_str());
    std::fclose(f);
  }
  std::printf("%s\n", o.json ? json.c_str() : rl::compare_table(rows).c_str());
}

}  // namespace

CLI::Option* add_physics_option(CLI::App* cmd, std::string& target, const std::string& what) {
  return cmd
      ->add_option(
          "--physics", target,
          "physics engine, bullet or mujoco (" + what + "; this build has " +
              [] {
                std::string s;
                for (const std::string& p : sim::available_physics())
                  s += (s.empty() ? "" : ", ") + p;
                return s;
              }() +
              ")")
      ->check(CLI::IsMember({"bullet", "mujoco"}));
}

void add_sim_commands(CLI::App& app, CLI::App& bench) {
  CLI::App* sim = app.add_subcommand("sim", "Simulate morphologies");
  sim->require_subcommand(1);
  auto run_opt = std::make_shared<RunOptions>();
  CLI::App* run = sim->add_subcommand("run", "Roll out a zero or random policy and print episodes");
  run->add_option("--morph", run_opt->morph, "benchmark name or MJCF path")->required();
  run->add_option("--steps", run_opt->steps, "environment steps in all")->capture_default_str();
  run->add_option("--policy", run_opt->policy, "zero or random")
      ->check(CLI::IsMember({"zero", "random"}))
      ->capture_default_str();
  run->add_option("--seed", run_opt->seed, "reset and policy seed")->capture_default_str();
  add_physics_option(run, run_opt->physics, "default bullet");
  run->callback([run_opt] { sim_run(*run_opt); });

  auto cmp_opt = std::make_shared<CompareOptions>();
  CLI::App* cmp = sim->add_subcommand(
      "compare", "Bullet against MuJoCo: returns, lengths, endings and drift, body by body");
  cmp->add_option("--morph", cmp_opt->morph, "benchmark name, MJCF path, or all (the 32 bodies)")
      ->required();
  cmp->add_option("--policy", cmp_opt->policy, "zero, random or both")
      ->check(CLI::IsMember({"zero", "random", "both"}))
      ->capture_default_str();
  cmp->add_option("--episodes", cmp_opt->cmp.episodes, "episodes per body, policy and backend")
      ->capture_default_str();
  cmp->add_option("--seed", cmp_opt->cmp.seed, "episode seeds")->capture_default_str();
  cmp->add_option("--threads", cmp_opt->cmp.threads, "bodies run side by side")
      ->capture_default_str();
  cmp->add_option("--drift-seconds", cmp_opt->cmp.drift_seconds,
                  "simulated time of the zero-action drift")
      ->capture_default_str();
  cmp->add_flag("--json", cmp_opt->json, "print JSON instead of the table");
  cmp->add_option("--out", cmp_opt->out, "also write the JSON to this file");
  cmp->callback([cmp_opt] { sim_compare(*cmp_opt); });

  auto bench_opt = std::make_shared<BenchOptions>();
  CLI::App* b =
      bench.add_subcommand("sim", "Environment steps per second, one thread, per morphology");
  b->add_option("--morph", bench_opt->morph,
                "benchmark name or MJCF path (default: the four templates)");
  b->add_flag("--all", bench_opt->all, "all 32 benchmark morphologies");
  b->add_option("--steps", bench_opt->steps, "timed environment steps per morphology")
      ->capture_default_str();
  b->add_flag("--json", bench_opt->json, "one JSON object per morphology");
  add_physics_option(b, bench_opt->physics, "default bullet");
  b->callback([bench_opt] { bench_sim(*bench_opt); });
}

}  // namespace anymorph::tools
