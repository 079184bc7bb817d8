// Smoke runs of the real training loop on tiny settings, and the kill-and-resume test.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

#include "core/build_info.h"
#include "morphologies/library.h"
#include "morphologies/mjcf.h"
#include "morphologies/tasks.h"
#include "policy/io/safetensors.h"
#include "rl/checkpoint.h"
#include "rl/evaluate.h"
#include "rl/run_io.h"
#include "rl/trainer.h"
#include "sim/env.h"
#include "test_dirs.h"
#include "tiny_run.h"

namespace fs = std::filesystem;
using namespace anymorph;

using anymorph::test::fresh_dir;
using anymorph::test::quiet_options;
using anymorph::test::slurp;
using anymorph::test::tiny_config;

TEST_CASE("a short training run has finite losses and moves the weights") {
  const auto dir = fresh_dir("smoke");
  rl::Td3Config cfg = tiny_config();
  // The initial actor, as the learner builds it from the seed.
  rl::Td3Learner fresh(cfg, rl::model_config_for(cfg));
  std::vector<float> before(fresh.actor().params().begin(), fresh.actor().params().end());

  rl::TrainOptions opt = quiet_options(dir);
  const auto s = rl::train(cfg, opt);
  CHECK(s.env_steps == 300);
  CHECK(s.rounds == 6);  // 50-step episodes of one body
  CHECK(s.updates == 300);

  const auto log = rl::read_log((dir / "log.csv").string());
  REQUIRE(log.rows.size() == 6);
  const int cl = log.column("critic_loss"), al = log.column("actor_loss");
  REQUIRE(cl >= 0);
  for (const auto& r : log.rows) {
    CHECK(std::isfinite(r[cl]));
    CHECK(std::isfinite(r[al]));
  }
  auto actor = rl::load_actor(dir.string());
  double moved = 0;
  for (std::size_t i = 0; i < before.size(); ++i)
    moved = std::max(moved, double(std::abs(actor.params()[i] - before[i])));
  CHECK(moved > 1e-4);
  // The run directory is complete: a config that reads back to the same configuration, with the
  // critic it trained named instead of "auto".
  rl::Td3Config recorded = cfg;
  recorded.critic = rl::effective_critic(cfg);
  CHECK(rl::config_to_toml(rl::read_run_config(dir.string())) == rl::config_to_toml(recorded));
  fs::remove_all(dir);
}

TEST_CASE("training refuses to overwrite a run and rejects a changed config on resume") {
  const auto dir = fresh_dir("guard");
  rl::Td3Config cfg = tiny_config();
  cfg.total_steps = 100;
  rl::TrainOptions opt = quiet_options(dir);
  rl::train(cfg, opt);
  CHECK_THROWS_WITH(rl::train(cfg, opt), Catch::Contains("already holds a run"));
  opt.resume = true;
  rl::Td3Config other = cfg;
  other.lr = 1e-3;
  CHECK_THROWS_WITH(rl::train(other, opt), Catch::Contains("another configuration"));
  // A corrupt checkpoint is reported, not trusted.
  {
    std::fstream f(dir / "checkpoint.bin", std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(40);
    f.put('\x7f');
  }
  CHECK_THROWS_WITH(rl::train(cfg, opt), Catch::Contains("checksum mismatch"));
  fs::remove_all(dir);
}

namespace {

// Trains `body` straight and, separately, kills the same run after its first checkpoint and
// resumes it: both must end bit for bit alike.
void check_kill_and_resume(const std::string& body, const std::string& physics) {
  const auto a = fresh_dir("straight_" + physics), b = fresh_dir("killed_" + physics);
  const std::string bin = ANYMORPH_BIN;
  const std::string common =
      " --morphs " + body + " --physics " + physics +
      " --preset tiny --steps 600 --start-steps 100"
      " --max-episode-steps 50 --checkpoint-every 100 --batch-size 16 --threads 1 --seed 5 --quiet";
  REQUIRE(std::system(
              (bin + " train" + common + " --out " + a.string() + " > /dev/null").c_str()) == 0);

  // Start the same run, kill it (SIGKILL, no cleanup) once its first checkpoint exists.
  const pid_t pid = fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    const std::string cmd =
        "exec " + bin + " train" + common + " --out " + b.string() + " > /dev/null";
    execl("/bin/sh", "sh", "-c", cmd.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  const auto ck = b / "checkpoint.bin";
  std::string first_counters;
  for (int i = 0; i < 2000; ++i) {
    if (fs::exists(ck)) {
      // The checkpoint exists: read its counters, then kill the run wherever it is.
      ::kill(pid, SIGKILL);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  REQUIRE(fs::exists(ck));
  const auto killed = rl::Checkpoint::load(ck.string());
  std::istringstream cs(killed.get("counters"));
  int64_t at_kill = 0;
  cs >> at_kill;
  INFO("killed run's last checkpoint at step " << at_kill);
  CHECK(at_kill >= 100);
  REQUIRE(std::system(
              (bin + " train --resume --out " + b.string() + " --quiet > /dev/null").c_str()) == 0);

  // Same counters and bit-identical weights, optimiser state and random-number state.
  const auto ca = rl::Checkpoint::load((a / "checkpoint.bin").string());
  const auto cb = rl::Checkpoint::load(ck.string());
  std::istringstream sa(ca.get("counters")), sb(cb.get("counters"));
  int64_t steps_a, rounds_a, updates_a, steps_b, rounds_b, updates_b;
  sa >> steps_a >> rounds_a >> updates_a;
  sb >> steps_b >> rounds_b >> updates_b;
  CHECK(steps_a == 600);
  CHECK(steps_a == steps_b);
  CHECK(rounds_a == rounds_b);
  CHECK(updates_a == updates_b);
  CHECK(ca.get("learner") == cb.get("learner"));
  CHECK(slurp(a / "actor.safetensors") == slurp(b / "actor.safetensors"));
  // The log has one row per round, none duplicated by the resume.
  CHECK(rl::read_log((b / "log.csv").string()).rows.size() == std::size_t(rounds_b));
  CHECK(rl::read_run_config(b.string()).physics == physics);
  fs::remove_all(a);
  fs::remove_all(b);
}

}  // namespace

TEST_CASE("a run killed mid-way resumes from its checkpoint to the same weights") {
  check_kill_and_resume("cheetah_2_back", "bullet");
}

TEST_CASE("a MuJoCo run killed mid-way resumes from its checkpoint to the same weights") {
  if (!sim::physics_available(sim::Physics::mujoco)) {
    WARN("this build has no MuJoCo backend");
    return;
  }
  check_kill_and_resume("walker_3_main", "mujoco");
}

TEST_CASE("interleaved updates: same count per body, every body trains the actor") {
  rl::Td3Config cfg = tiny_config();
  cfg.policy_freq = 2;
  const std::vector<std::string> names = {"cheetah_2_back", "cheetah_3_front", "cheetah_2_front"};
  std::vector<rl::MorphSpec> specs;
  std::vector<rl::ReplayBuffer> buffers;
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  for (const auto& n : names) {
    const auto m = morph::resolve_morphology(n);
    sim::Env env(m);
    specs.push_back(rl::spec_of(env, m));
    buffers.emplace_back(64, specs.back().obs_dim(), specs.back().act_dim());
    std::vector<double> s(specs.back().obs_dim()), a(specs.back().act_dim()), s2(s.size());
    for (int i = 0; i < 64; ++i) {
      for (auto* v : {&s, &a, &s2})
        for (double& x : *v) x = u(rng);
      buffers.back().add(s, a, u(rng), s2, false);
    }
  }
  rl::Td3Learner seq(cfg, rl::model_config_for(cfg)), inter(cfg, rl::model_config_for(cfg));
  REQUIRE(std::equal(seq.actor().params().begin(), seq.actor().params().end(),
                     inter.actor().params().begin()));
  rl::UpdateStats s_seq, s_int;
  for (std::size_t k = 0; k < specs.size(); ++k) seq.train(specs[k], buffers[k], 4, s_seq);
  inter.train_interleaved(specs, buffers, 4, s_int);
  // Three bodies, four updates each: twelve critic updates and six actor updates either way;
  // interleaved, each body's second and fourth updates are its actor updates.
  CHECK(s_seq.critic_updates == 12);
  CHECK(s_seq.actor_updates == 6);
  CHECK(s_int.critic_updates == 12);
  CHECK(s_int.actor_updates == 6);
  CHECK(std::isfinite(s_int.critic_loss));
  CHECK(std::isfinite(s_int.actor_loss));
  // The order is not cosmetic: the same updates in another order end in other weights.
  double diff = 0;
  for (std::size_t i = 0; i < seq.actor().params().size(); ++i)
    diff = std::max(diff, double(std::abs(seq.actor().params()[i] - inter.actor().params()[i])));
  CHECK(diff > 1e-6);
  // Mismatched inputs are refused.
  CHECK_THROWS(inter.train_interleaved(std::span(specs).first(2), buffers, 1, s_int));
  // And the trainer names the field when the order is unknown.
  const auto dir = fresh_dir("order");
  cfg.update_order = "random";
  rl::TrainOptions opt = quiet_options(dir);
  CHECK_THROWS_WITH(rl::train(cfg, opt), Catch::Contains("--update-order"));
  fs::remove_all(dir);
}

TEST_CASE("an interleaved run of two bodies trains with finite losses") {
  const auto dir = fresh_dir("interleaved");
  rl::Td3Config cfg = tiny_config();
  cfg.morphs = {"cheetah_2_back", "cheetah_3_front"};
  cfg.update_order = "interleaved";
  cfg.total_steps = 200;
  rl::TrainOptions opt = quiet_options(dir);
  const auto s = rl::train(cfg, opt);
  CHECK(s.env_steps == 200);
  CHECK(s.updates == 200);
  const auto log = rl::read_log((dir / "log.csv").string());
  const int cl = log.column("critic_loss");
  REQUIRE(cl >= 0);
  for (const auto& r : log.rows) CHECK(std::isfinite(r[cl]));
  CHECK(rl::read_run_config(dir.string()).update_order == "interleaved");
  fs::remove_all(dir);
}

TEST_CASE("training at medium matmul precision: bf16 products everywhere, deterministic") {
  rl::Td3Config cfg = tiny_config();
  cfg.matmul_precision = "medium";
  const rl::Td3Learner learner(cfg, rl::model_config_for(cfg));
  CHECK(learner.actor().matmul_precision() == policy::MatmulPrecision::medium);
  CHECK(learner.critic().matmul_precision() == policy::MatmulPrecision::medium);

  // the same seed gives the same weights; the float run gives other ones (bf16 rounding)
  auto train_to = [](const rl::Td3Config& c, const std::string& name) {
    const auto dir = fresh_dir(name);
    rl::train(c, quiet_options(dir));
    policy::Model<float> actor = rl::load_actor(dir.string());
    CHECK(rl::read_run_config(dir.string()).matmul_precision == c.matmul_precision);
    fs::remove_all(dir);
    return std::vector<float>(actor.params().begin(), actor.params().end());
  };
  const std::vector<float> a = train_to(cfg, "medium_a"), b = train_to(cfg, "medium_b");
  CHECK(a == b);
  rl::Td3Config hi = cfg;
  hi.matmul_precision = "highest";
  const std::vector<float> h = train_to(hi, "highest");
  double diff = 0;
  for (std::size_t i = 0; i < a.size(); ++i) diff = std::max(diff, double(std::abs(a[i] - h[i])));
  for (float x : a) REQUIRE(std::isfinite(x));
  if (policy::bf16_matmul_available()) CHECK(diff > 0);

  rl::Td3Config bad = cfg;
  bad.matmul_precision = "fast";
  CHECK_THROWS_WITH(rl::Td3Learner(bad, rl::model_config_for(bad)),
                    Catch::Contains("fast") && Catch::Contains("highest"));
}

// Rewrites both records of the run in `dir` (config.toml and the checkpoint's config) with `edit`,
// as a run of an older build has them; returns the new config.toml text.
template <class Edit>
std::string edit_records(const fs::path& dir, Edit edit) {
  const std::string toml = (dir / "config.toml").string();
  const std::string text = edit(slurp(toml));
  std::ofstream(toml, std::ios::trunc) << text;
  const std::string ckpt = (dir / "checkpoint.bin").string();
  rl::Checkpoint ck = rl::Checkpoint::load(ckpt);
  ck.put("config", edit(ck.get("config")));
  ck.save(ckpt);
  return text;
}

TEST_CASE("a run recorded before the observation layout existed reads and resumes as benchmark") {
  const auto dir = fresh_dir("pre_layout");
  rl::Td3Config cfg = tiny_config();
  cfg.observation = "benchmark";
  cfg.total_steps = 200;
  rl::train(cfg, quiet_options(dir));
  // Remove the key from both records, as a run of an older build has them.
  auto drop_layout = [](std::string text) {
    std::string out, line;
    std::istringstream is(text);
    while (std::getline(is, line))
      if (line.rfind("observation", 0) != 0 && line.find("observation layout") == std::string::npos)
        out += line + "\n";
    return out;
  };
  const std::string old_toml = edit_records(dir, drop_layout);
  REQUIRE(old_toml.find("observation =") == std::string::npos);
  // Without the key, a config file means the benchmark layout (it was written before the default
  // changed); with it, what it says.
  CHECK(rl::read_run_config(dir.string()).observation == "benchmark");
  CHECK(rl::parse_config_toml(old_toml, "old").observation == "benchmark");
  CHECK(rl::parse_config_toml(old_toml + "observation = \"restricted\"\n", "new").observation ==
        "restricted");
  CHECK(rl::Td3Config{}.observation == "restricted");
  // `train --resume` continues it with its own config.
  rl::Td3Config resumed = rl::read_run_config(dir.string());
  resumed.total_steps = 300;
  rl::TrainOptions opt = quiet_options(dir);
  opt.resume = true;
  CHECK(rl::train(resumed, opt).env_steps == 300);
  CHECK(rl::load_policy(dir.string())->observation() == "benchmark");
  // Resuming it with the new default is another experiment, refused.
  rl::Td3Config other = resumed;
  other.observation = "restricted";
  other.total_steps = 400;
  CHECK_THROWS_WITH(rl::train(other, opt), Catch::Contains("another configuration"));
  fs::remove_all(dir);
}

TEST_CASE("a run records the critic it trains; a record of \"auto\" resumes as the limb critic") {
  const auto dir = fresh_dir("critic_record");
  rl::Td3Config cfg = tiny_config();
  cfg.total_steps = 200;
  REQUIRE(cfg.critic == "auto");
  rl::train(cfg, quiet_options(dir));
  CHECK_THAT(slurp(dir / "config.toml"), Catch::Contains("critic = \"smp\""));
  fs::remove_all(dir);
  cfg.critic = "amorpheus";
  rl::train(cfg, quiet_options(dir));
  const std::string toml = (dir / "config.toml").string();
  REQUIRE_THAT(slurp(toml), Catch::Contains("critic = \"amorpheus\""));
  // Records of older builds hold "auto", which then gave the AnyMorph actor the limb critic.
  auto to_auto = [](std::string text) {
    const std::string from = "critic = \"amorpheus\"";
    const auto at = text.find(from);
    REQUIRE(at != std::string::npos);
    return text.replace(at, from.size(), "critic = \"auto\"");
  };
  edit_records(dir, to_auto);
  CHECK(rl::read_run_config(dir.string()).critic == "amorpheus");
  rl::TrainOptions opt = quiet_options(dir);
  opt.resume = true;
  // Today's default critic is another one: refused by name, and the run is left as it was.
  rl::Td3Config other = cfg;
  other.critic = "auto";
  other.total_steps = 300;
  CHECK_THROWS_WITH(rl::train(other, opt), Catch::Contains("trains the amorpheus critic") &&
                                               Catch::Contains("--critic amorpheus"));
  CHECK(rl::read_log((dir / "log.csv").string()).rows.size() == 4);
  rl::Td3Config resumed = cfg;
  resumed.total_steps = 300;
  CHECK(rl::train(resumed, opt).env_steps == 300);
  CHECK_THAT(slurp(toml), Catch::Contains("critic = \"amorpheus\""));
  fs::remove_all(dir);
}

TEST_CASE("validation bodies leave training, never change it, keep the best actor and resume") {
  rl::Td3Config cfg = tiny_config();
  cfg.morphs = {"walker_2_main", "walker_3_main"};
  cfg.total_steps = 600;
  // Held back from the training list (walker_3_main) and from outside it (walker_4_main).
  rl::Td3Config held = cfg;
  held.validation = {"walker_3_main", "walker_4_main"};
  held.validation_every = 200;
  const auto trained = rl::training_morphologies(held);
  REQUIRE(trained.size() == 1);
  CHECK(trained[0].name == "walker_2_main");
  CHECK(rl::split_morphologies(held, "validation").size() == 2);
  CHECK_THROWS_WITH(rl::split_morphologies(cfg, "validation"),
                    Catch::Contains("no validation bodies"));
  rl::Td3Config none_left = held;
  none_left.validation.push_back("walker_2_main");
  CHECK_THROWS_WITH(rl::training_morphologies(none_left), Catch::Contains("none is left to train"));

  // The same training run with and without validation: bit-identical learner state.
  const auto plain = fresh_dir("val_plain"), val = fresh_dir("val_on"),
             resumed = fresh_dir("val_resumed");
  rl::Td3Config same = held;
  same.validation = {};
  same.morphs = {"walker_2_main"};
  rl::train(same, quiet_options(plain));
  rl::train(held, quiet_options(val));
  CHECK(rl::Checkpoint::load((plain / "checkpoint.bin").string()).get("learner") ==
        rl::Checkpoint::load((val / "checkpoint.bin").string()).get("learner"));
  CHECK_FALSE(fs::exists(plain / "validation.csv"));

  // One row per validation (every 200 steps and at the end); the best row's actor is kept.
  const rl::LogTable t = rl::read_log((val / "validation.csv").string());
  REQUIRE(t.rows.size() == 3);
  CHECK(t.header == std::vector<std::string>{"step", "return/walker_3_main", "return/walker_4_main",
                                             "mean_return", "best"});
  CHECK(t.rows.back()[0] == 600);
  double best = -1e300;
  int best_row = -1;
  for (int i = 0; i < 3; ++i) {
    CHECK(t.rows[i][3] == Approx((t.rows[i][1] + t.rows[i][2]) / 2).epsilon(1e-4));
    if (t.rows[i][3] > best) best = t.rows[i][3], best_row = i;
    CHECK(t.rows[i][4] == (best_row == i ? 1 : 0));
  }
  REQUIRE(fs::exists(val / "actor_best_val.safetensors"));
  // The kept actor scores what its row says on the validation bodies.
  rl::EvalOptions eo;
  eo.threads = 1;
  const auto kept = rl::load_actor_weights((val / "actor_best_val.safetensors").string());
  CHECK(rl::evaluate(kept.get(), rl::split_morphologies(held, "validation"), eo).overall.mean ==
        Approx(best).epsilon(1e-4));

  // Stopped right after its checkpoint at step 200, then resumed: the same record and actor.
  struct Stop {};
  rl::TrainOptions opt = quiet_options(resumed);
  opt.on_checkpoint = [](int64_t step) {
    if (step >= 200) throw Stop{};
  };
  CHECK_THROWS_AS(rl::train(held, opt), Stop);
  opt.on_checkpoint = nullptr;
  opt.resume = true;
  rl::train(held, opt);
  CHECK(slurp(val / "validation.csv") == slurp(resumed / "validation.csv"));
  CHECK(slurp(val / "actor_best_val.safetensors") == slurp(resumed / "actor_best_val.safetensors"));
  // Each invocation names the binary that ran it, from the step it started at.
  std::istringstream sessions(slurp(resumed / "sessions.csv"));
  std::vector<std::string> lines;
  for (std::string line; std::getline(sessions, line);) lines.push_back(line);
  REQUIRE(lines.size() == 3);
  CHECK(lines[0] == "start_step,commit,started_utc");
  const std::string commit = std::string(",") + core::source_commit() + ",";
  CHECK(lines[1].rfind("0" + commit, 0) == 0);
  const int64_t resumed_at = std::stoll(lines[2].substr(0, lines[2].find(',')));
  CHECK(resumed_at >= 200);
  CHECK(resumed_at < 600);
  CHECK(lines[2].find(commit) != std::string::npos);
  fs::remove_all(plain);
  fs::remove_all(val);
  fs::remove_all(resumed);
}

TEST_CASE(
    "added training bodies join the task's; held-out structures are refused for training and "
    "validation") {
  const fs::path dir = fresh_dir("add_morphs");
  fs::create_directories(dir);
  // A length variant of a training walker, written as MJCF: a path the run can resume from.
  const morph::Morphology v =
      morph::length_variants(morph::make_benchmark("walker_2_main"), 1, 3)[0];
  const std::string path = (dir / (v.name + ".xml")).string();
  std::ofstream(path) << morph::write_mjcf(v);
  rl::Td3Config cfg = tiny_config();
  cfg.task = "walkers";
  cfg.morphs = {};
  cfg.add_morphs = {path};
  const auto trained = rl::training_morphologies(cfg);
  const auto& task_train = morph::find_task("walkers").train;
  REQUIRE(trained.size() == task_train.size() + 1);
  for (std::size_t i = 0; i < task_train.size(); ++i) CHECK(trained[i].name == task_train[i]);
  CHECK(trained.back().name == v.name);
  // The held-out split is still the task's.
  const auto test = rl::split_morphologies(cfg, "test");
  REQUIRE(test.size() == morph::find_task("walkers").test.size());
  CHECK(test[0].name == morph::find_task("walkers").test[0]);

  rl::Td3Config twice = cfg;
  twice.add_morphs = {path, "walker_2_main"};
  CHECK_THROWS_WITH(rl::training_morphologies(twice),
                    Catch::Contains("walker_2_main is already in the training set"));

  // A held-out body, by name or as a length variant of it (same structure), is refused by name.
  const std::string held_out = morph::find_task("walkers").test[0];
  rl::Td3Config named = cfg;
  named.add_morphs = {held_out};
  CHECK_THROWS_WITH(rl::training_morphologies(named),
                    Catch::Contains("--add-morphs " + held_out) && Catch::Contains("held-out"));
  const morph::Morphology leak = morph::length_variants(morph::make_benchmark(held_out), 1, 3)[0];
  const std::string leak_path = (dir / (leak.name + ".xml")).string();
  std::ofstream(leak_path) << morph::write_mjcf(leak);
  rl::Td3Config leaked = cfg;
  leaked.add_morphs = {path, leak_path};
  CHECK_THROWS_WITH(
      rl::training_morphologies(leaked),
      Catch::Contains(leak_path) && Catch::Contains("has the structure of " + held_out));
  // So is its mirror image: walker_6_main with the left foot missing instead of the right.
  const morph::Morphology mirror = morph::make_variant(
      "walker_7_main", {{morph::Operation::Kind::Prune, "left3", 1}}, "walker_6_mirror");
  const std::string mirror_path = (dir / "walker_6_mirror.xml").string();
  std::ofstream(mirror_path) << morph::write_mjcf(mirror);
  rl::Td3Config mirrored = cfg;
  mirrored.add_morphs = {mirror_path};
  CHECK_THROWS_WITH(rl::training_morphologies(mirrored),
                    Catch::Contains(mirror_path) &&
                        Catch::Contains("has the mirrored structure of walker_6_main"));
  // Choosing a run on a held-out structure is refused the same way.
  rl::Td3Config chosen = cfg;
  chosen.validation = {leak_path};
  CHECK_THROWS_WITH(rl::split_morphologies(chosen, "validation"),
                    Catch::Contains("--validation " + leak_path) && Catch::Contains(held_out));
  fs::remove_all(dir);
}
