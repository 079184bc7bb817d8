// The baselines end to end: limb views from the morphology library, short TD3 runs of Amorpheus
// and SMP, an exact resume, the CLI (train, eval, act, errors) and the three-model experiment.

#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "cli_run.h"
#include "morphologies/library.h"
#include "morphologies/tasks.h"
#include "policy/io/safetensors.h"
#include "rl/attention_map.h"
#include "rl/episode.h"
#include "rl/evaluate.h"
#include "rl/run_io.h"
#include "rl/trainer.h"
#include "sim/env.h"
#include "test_dirs.h"
#include "tiny_run.h"
#include "tools/bench_policy.h"

namespace fs = std::filesystem;
using namespace anymorph;
using anymorph::test::run;
using anymorph::test::Run;

using anymorph::test::fresh_dir;
using anymorph::test::slurp;

using anymorph::test::quiet_options;
using anymorph::test::tiny_config;

TEST_CASE("limb view of cheetah_7_full: 7 bodies in pre-order, a torso without motor, 6 motors") {
  const morph::Morphology m = morph::make_benchmark("cheetah_7_full");
  const morph::LimbView v = morph::limb_view(m);
  CHECK(v.parent == std::vector<int>{-1, 0, 1, 2, 0, 4, 5});
  CHECK(v.children == std::vector<int>{2, 1, 1, 0, 1, 1, 0});
  CHECK(v.max_children() == 2);
  REQUIRE(v.motor_body.size() == 6);
  // The action order is the simulator's: motor j drives the hinge of body motor_body[j].
  const sim::Env env(m);
  for (int j = 0; j < 6; ++j) CHECK(env.model().motor_dof[j] == v.motor_body[j] + 2);
  CHECK(std::find(v.motor_body.begin(), v.motor_body.end(), 0) == v.motor_body.end());
  // bench policy's baselines run on this tree
  std::vector<int> parent, motor_body;
  policy::bench_limbs(133, 6, parent, motor_body);
  CHECK(parent == v.parent);
  // MorphSpec carries it, observation blocks of 19 per body
  const rl::MorphSpec s = rl::spec_of(env, m);
  CHECK(s.obs_dim() == 19 * int(s.parent.size()));
  CHECK(s.motor_body == v.motor_body);
}

TEST_CASE("max_children of the benchmark tasks' training bodies") {
  auto of_task = [](const std::string& task) {
    std::vector<morph::Morphology> ms;
    for (const auto& n : morph::find_task(task).train) ms.push_back(morph::make_benchmark(n));
    return morph::max_children(ms);
  };
  CHECK(of_task("cheetahs") == 2);
  // Every body of every benchmark morphology has at most the most children of its template.
  for (const auto& n : morph::benchmark_names()) {
    const morph::Morphology m = morph::make_benchmark(n);
    CHECK(morph::limb_view(m).max_children() <=
          morph::limb_view(morph::family_template(m.family)).max_children());
  }
}

TEST_CASE("amorpheus and smp train a few hundred steps with finite losses and moved weights") {
  for (const std::string model : {"amorpheus", "smp"}) {
    INFO(model);
    const auto dir = fresh_dir("smoke_" + model);
    const rl::Td3Config cfg = tiny_config(model);
    rl::Td3Learner fresh(cfg, rl::network_spec_for(cfg, 1));
    const std::vector<float> before(fresh.actor().params().begin(), fresh.actor().params().end());
    rl::TrainOptions opt = quiet_options(dir);
    const auto s = rl::train(cfg, opt);
    CHECK(s.env_steps == 300);
    CHECK(s.updates == 300);
    const auto log = rl::read_log((dir / "log.csv").string());
    const int cl = log.column("critic_loss"), al = log.column("actor_loss");
    REQUIRE(cl >= 0);
    for (const auto& r : log.rows) {
      CHECK(std::isfinite(r[cl]));
      CHECK(std::isfinite(r[al]));
    }
    const auto actor = rl::load_policy(dir.string());
    CHECK(actor->family() == model);
    REQUIRE(actor->params().size() == before.size());
    double moved = 0;
    for (std::size_t i = 0; i < before.size(); ++i)
      moved = std::max(moved, double(std::abs(actor->params()[i] - before[i])));
    CHECK(moved > 1e-4);
    // AnyMorph-only tools say so instead of misreading the file.
    CHECK_THROWS_WITH(rl::load_actor(dir.string()), Catch::Contains("cross-attention"));
    fs::remove_all(dir);
  }
}

TEST_CASE("the anymorph actor trains with amorpheus's limb critic as in the authors' runs") {
  const auto dir = fresh_dir("critic");
  rl::Td3Config cfg = tiny_config("anymorph");
  cfg.critic = "amorpheus";
  rl::Td3Learner fresh(cfg, rl::network_spec_for(cfg, 1));
  CHECK(fresh.actor().family() == "anymorph");
  CHECK(fresh.critic().family() == "amorpheus");
  CHECK(fresh.critic().kind() == policy::Kind::Critic);
  const std::vector<float> before(fresh.actor().params().begin(), fresh.actor().params().end());
  rl::TrainOptions opt = quiet_options(dir);
  const auto s = rl::train(cfg, opt);
  CHECK(s.updates == 300);
  const auto log = rl::read_log((dir / "log.csv").string());
  const int cl = log.column("critic_loss");
  REQUIRE(cl >= 0);
  for (const auto& r : log.rows) CHECK(std::isfinite(r[cl]));
  // The exported actor is a plain AnyMorph actor: eval and act need no limbs.
  const policy::Model<float> actor = rl::load_actor(dir.string());
  double moved = 0;
  for (std::size_t i = 0; i < before.size(); ++i)
    moved = std::max(moved, double(std::abs(actor.params()[i] - before[i])));
  CHECK(moved > 1e-4);
  CHECK(rl::read_run_config(dir.string()).critic == "amorpheus");
  rl::Td3Config bad = cfg;
  bad.critic = "mlp";
  CHECK_THROWS_WITH(rl::Td3Learner(bad, rl::network_spec_for(bad, 1)),
                    Catch::Contains("unknown") && Catch::Contains("amorpheus"));
  fs::remove_all(dir);
}

TEST_CASE("per-model learning rate and clipping unless given explicitly") {
  rl::Td3Config c;
  CHECK(rl::effective_lr(c) == 3e-4);  // the default, settled by experiment (docs/defaults.md)
  c.lr = -1;                           // the paper's per-model values
  CHECK(rl::effective_lr(c) == 5e-5);
  CHECK(rl::effective_grad_clip(c) == 0.1);
  c.model = "amorpheus";
  CHECK(rl::effective_lr(c) == 1e-4);
  CHECK(rl::effective_grad_clip(c) == 0.1);
  c.model = "smp";
  CHECK(rl::effective_lr(c) == 1e-4);
  CHECK(rl::effective_grad_clip(c) == 0.0);
  c.lr = 2e-4;
  c.grad_clip = 0.5;
  CHECK(rl::effective_lr(c) == 2e-4);
  CHECK(rl::effective_grad_clip(c) == 0.5);
}

TEST_CASE("resolve reads a config's strings and defaults once, naming the flag of a bad field") {
  rl::Td3Config c;
  c.model = "smp";
  c.lr = -1;
  c.update_order = "sequential";
  c.matmul_precision = "medium";
  const rl::ResolvedTd3 r = rl::resolve(c);
  CHECK(r.update_order == rl::UpdateOrder::sequential);
  CHECK(r.matmul_precision == policy::MatmulPrecision::medium);
  CHECK(r.critic_family == "smp");
  CHECK(r.lr == rl::effective_lr(c));
  CHECK(r.grad_clip == rl::effective_grad_clip(c));
  rl::Td3Config bad = c;
  bad.update_order = "random";
  CHECK_THROWS_WITH(rl::resolve(bad), Catch::Contains("--update-order"));
  bad = c;
  bad.matmul_precision = "fast";
  CHECK_THROWS_WITH(rl::resolve(bad), Catch::Contains("--matmul-precision"));
  bad = c;
  bad.critic = "mlp";
  CHECK_THROWS_WITH(rl::resolve(bad), Catch::Contains("--critic"));
  bad = c;
  bad.model = "mlp";
  CHECK_THROWS_WITH(rl::resolve(bad), Catch::Contains("--model"));
  bad = c;
  bad.observation = "full";
  CHECK_THROWS_WITH(rl::resolve(bad), Catch::Contains("--observation"));
  CHECK(rl::resolve(c).observation == sim::Observation::restricted);
}

TEST_CASE("a restricted-observation run's actor carries its layout into evaluation") {
  for (const std::string model : {"anymorph", "smp"}) {
    INFO(model);
    const auto dir = fresh_dir("restricted_" + model);
    rl::Td3Config cfg = tiny_config(model);
    cfg.observation = "restricted";
    rl::train(cfg, quiet_options(dir));
    const std::string file = (dir / "actor.safetensors").string();
    CHECK(policy::read_safetensors(file).metadata.at("observation") == "restricted");
    const auto actor = rl::load_policy(dir.string());
    CHECK(actor->observation() == "restricted");
    // Evaluation feeds the actor the layout it learned on: the same weights read the
    // benchmark layout act differently.
    rl::EvalOptions eo;
    eo.episodes = 1;
    eo.threads = 1;
    eo.max_episode_steps = 50;
    const std::vector<morph::Morphology> body{morph::make_benchmark("cheetah_2_back")};
    const double own = rl::evaluate(actor.get(), body, eo).overall.mean;
    auto other = rl::load_policy(dir.string());
    other->set_observation("benchmark");
    CHECK(rl::evaluate(other.get(), body, eo).overall.mean != own);
    rl::EpisodeOptions po;
    po.max_steps = 50;
    po.seed = eo.seed;  // evaluate's first episode seed for the first body
    CHECK(rl::run_episode(*actor, body[0], po).ret == Approx(own).epsilon(1e-9));
    const std::vector<std::string> names =
        rl::sensor_names(sim::compile_model(body[0]), sim::Observation::restricted);
    CHECK(names[17] == "torso:velocity");
    CHECK(names[19 + 18] == "bthigh:zero");
    // A file of the benchmark layout has no key, as files made before the layout existed.
    policy::save_network(file, *other);
    CHECK(policy::read_safetensors(file).metadata.count("observation") == 0);
    CHECK(rl::load_policy(dir.string())->observation() == "benchmark");
    // A layout this build does not know is an error naming the file and the key.
    policy::SafeTensors st = policy::read_safetensors(file);
    st.metadata["observation"] = "everything";
    policy::write_safetensors(file, st);
    CHECK_THROWS_WITH(rl::load_policy(dir.string()),
                      Catch::Contains(file) && Catch::Contains("'observation'") &&
                          Catch::Contains("benchmark or restricted"));
    fs::remove_all(dir);
  }
}

TEST_CASE("the training defaults are the settings that learned (docs/defaults.md)") {
  const rl::Td3Config c;
  CHECK(c.critic == "auto");
  CHECK(rl::effective_critic(c) == "smp");  // the AnyMorph actor with SMP's critic
  rl::Td3Config m = c;
  for (const char* model : {"amorpheus", "smp"}) {
    m.model = model;
    CHECK(rl::effective_critic(m) == model);  // each baseline with its own critic
  }
  m.model = "anymorph";
  m.critic = "";
  CHECK(rl::effective_critic(m) == "anymorph");  // the model's own: the token critic
  m.critic = "mlp";
  CHECK_THROWS_WITH(rl::effective_critic(m), Catch::Contains("unknown"));
  CHECK(c.update_order == "interleaved");
  CHECK(c.lr == 3e-4);
  CHECK(c.tau == 0.005);
  CHECK(c.batch_size == 64);
  CHECK(c.start_steps == 5'000);
  CHECK(c.total_steps == 300'000);
  CHECK(c.preset == "small");
  CHECK(c.observation == "restricted");
  CHECK(c.critic_act_k_max == 1000);
  CHECK(c.max_episode_steps == 1000);
  // Unchanged from the paper.
  CHECK(c.discount == 0.99);
  CHECK(c.policy_noise == 0.2);
  CHECK(c.noise_clip == 0.5);
  CHECK(c.expl_noise == 0.126);
  CHECK(c.policy_freq == 2);
  CHECK(rl::effective_grad_clip(c) == 0.1);
}

TEST_CASE("the medium preset sits between small and paper in every family") {
  rl::Td3Config c;
  c.preset = "medium";
  const policy::NetworkSpec s = rl::network_spec_for(c, 2);
  CHECK(s.anymorph.d_model == 64);
  CHECK(s.anymorph.ff == 128);
  CHECK(s.anymorph.layers == 2);
  CHECK(s.anymorph.D == policy::ModelConfig::small().D);  // tokens and phi as small's
  CHECK(s.anymorph.M == policy::ModelConfig::small().M);
  CHECK(s.amorpheus.d_model == 64);
  CHECK(s.amorpheus.layers == 2);
  CHECK(s.smp.hidden1 == 128);
  CHECK(s.smp.hidden2 == 128);
  for (const char* p : {"small", "medium", "paper"}) {
    c.preset = p;
    CHECK_NOTHROW(rl::network_spec_for(c, 2));
  }
  CHECK(rl::network_spec_for(c, 2).anymorph.d_model > 64);
  c.preset = "huge";
  CHECK_THROWS_WITH(rl::network_spec_for(c, 2), Catch::Contains("expected paper, medium"));
}

TEST_CASE("a checkpoint's network record from before obs_k_max reads as the paper's value") {
  // Resuming compares the records as parsed specs (rl/trainer.cpp): an older run still resumes.
  const std::string rec = policy::spec_to_string(rl::network_spec_for(rl::Td3Config{}, 2));
  const auto at = rec.find("obs_k_max = 1000\n");
  REQUIRE(at != std::string::npos);
  const std::string older =
      rec.substr(0, at) + rec.substr(at + std::string("obs_k_max = 1000\n").size());
  CHECK(policy::spec_to_string(policy::spec_from_string(older, "older")) == rec);
  rl::Td3Config low;
  low.obs_k_max = 10;
  CHECK(policy::spec_to_string(rl::network_spec_for(low, 2)) != rec);
}

TEST_CASE("a baseline run resumed from its checkpoint reaches the same weights") {
  for (const std::string model : {"amorpheus", "smp"}) {
    INFO(model);
    const auto a = fresh_dir("straight_" + model), b = fresh_dir("resumed_" + model);
    rl::Td3Config cfg = tiny_config(model);
    cfg.morphs = {"cheetah_2_back", "cheetah_3_front"};
    cfg.total_steps = 400;
    rl::TrainOptions opt = quiet_options(a);
    rl::train(cfg, opt);
    // The same run, stopped (as if killed) right after its checkpoint at step 200, then resumed.
    struct Stop {};
    opt.out_dir = b.string();
    opt.on_checkpoint = [](int64_t step) {
      if (step >= 200) throw Stop{};
    };
    CHECK_THROWS_AS(rl::train(cfg, opt), Stop);
    opt.on_checkpoint = nullptr;
    opt.resume = true;
    rl::train(cfg, opt);
    CHECK(slurp(a / "actor.safetensors") == slurp(b / "actor.safetensors"));
    // More steps on resume: the run goes on with the buffers it was started with.
    rl::Td3Config longer = cfg;
    longer.total_steps = 600;
    CHECK(rl::train(longer, opt).env_steps == 600);
    // A checkpoint of one model is not resumed as another.
    rl::Td3Config other = cfg;
    other.model = model == "smp" ? "amorpheus" : "smp";
    CHECK_THROWS_WITH(rl::train(other, opt),
                      Catch::Contains("holds a " + model + " run, not " + other.model));
    fs::remove_all(a);
    fs::remove_all(b);
  }
}

TEST_CASE("the CLI trains an smp run, then evaluates it and acts with it on another body") {
  const fs::path dir = fresh_dir("cli");
  const std::string runp = (dir / "run").string();
  Run t =
      run("train --model smp --morphs cheetah_2_back --preset tiny --steps 150 --start-steps 100"
          " --max-episode-steps 50 --batch-size 8 --threads 1 --lr -1 --out " +
          runp);
  INFO(t.out);
  REQUIRE(t.code == 0);
  // --lr -1: the paper's learning rate for the model.
  CHECK_THAT(t.out, Catch::Contains("model smp (preset tiny): lr 0.0001, gradient clip none"));
  CHECK_THAT(slurp(dir / "run" / "config.toml"), Catch::Contains("model = \"smp\""));
  Run e = run("eval --run " + runp + " --split train --episodes 2 --json");
  INFO(e.out);
  REQUIRE(e.code == 0);
  CHECK_THAT(e.out, Catch::Contains("\"morph\":\"cheetah_2_back\""));
  // A body with a two-child torso, for a model trained with one message slot: a clear error.
  Run a = run("act --weights " + runp + "/actor.safetensors --morph cheetah_7_full --json");
  CHECK(a.code != 0);
  CHECK_THAT(a.out, Catch::Contains("max_children"));
  // A body nobody trained on, within the slots.
  Run r = run("act --run " + runp + " --morph cheetah_3_front --json");
  INFO(r.out);
  REQUIRE(r.code == 0);
  CHECK_THAT(r.out, Catch::Contains("\"morph\":\"cheetah_3_front\""));
  Run att = run("attention --run " + runp + " --morph cheetah_2_back");
  CHECK(att.code != 0);
  CHECK_THAT(att.out, Catch::Contains("smp run, which has none"));
  Run bad =
      run("train --model foo --morphs cheetah_2_back --steps 10 --out " + (dir / "bad").string());
  CHECK(bad.code != 0);
  CHECK_THAT(bad.out, Catch::Contains("available: anymorph, amorpheus, smp"));
  Run bench = run("bench policy --model amorpheus --size small --reps 1 --no-td3 --threads 1");
  INFO(bench.out);
  CHECK(bench.code == 0);
  CHECK_THAT(bench.out, Catch::Contains("actor forward, batch 100"));
  fs::remove_all(dir);
}

TEST_CASE("experiment puts anymorph, amorpheus and smp side by side") {
  const fs::path d = fresh_dir("experiment");
  const Run r =
      run("experiment --models anymorph,amorpheus,smp --morphs cheetah_3_front --seeds 0 --steps 60"
          " --critic amorpheus --update-order interleaved"
          " --preset tiny --start-steps 40 --max-episode-steps 20 --batch-size 8"
          " --checkpoint-every 40 --replay-total 1000 --threads 1 --fractions 0,1 --quiet --out " +
          d.string());
  INFO(r.out);
  REQUIRE(r.code == 0);
  const std::string md = slurp(d / "summary.md");
  for (const char* m : {"anymorph", "amorpheus", "smp"}) {
    CHECK_THAT(md, Catch::Contains(std::string("| ") + m + " | 1 | 60 |"));
    CHECK(fs::exists(d / m / "seed0" / "eval_train_actor.json"));
    CHECK(fs::exists(d / m / "seed0" / "actor.safetensors"));
  }
  CHECK_THAT(md, Catch::Contains("| anymorph | cross-attention |"));
  CHECK_THAT(md, Catch::Contains("| amorpheus | random |"));
  CHECK_THAT(md, Catch::Contains("| smp | random |"));
  // --critic is the AnyMorph actor's: the baselines keep their own critics.
  CHECK(rl::read_run_config((d / "anymorph" / "seed0").string()).critic == "amorpheus");
  CHECK(rl::effective_critic(rl::read_run_config((d / "smp" / "seed0").string())) == "smp");
  CHECK(rl::effective_critic(rl::read_run_config((d / "amorpheus" / "seed0").string())) ==
        "amorpheus");
  CHECK(rl::read_run_config((d / "smp" / "seed0").string()).update_order == "interleaved");
  fs::remove_all(d);
}
