// The real binary: every experiment command fails with a clear message on a missing or
// incomplete run directory, and produces its files on a real (tiny) run.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "cli_run.h"
#include "rl/run_io.h"
#include "test_dirs.h"

namespace fs = std::filesystem;

namespace {

using anymorph::test::Run;
using anymorph::test::run;
using anymorph::test::slurp;

// An empty, existing scratch directory for this process.
fs::path fresh_dir(const std::string& name) {
  const fs::path d = anymorph::test::fresh_dir(name);
  fs::create_directories(d);
  return d;
}

bool is_png(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  char h[8] = {};
  f.read(h, 8);
  return f.gcount() == 8 && std::string(h + 1, 3) == "PNG";
}

}  // namespace

TEST_CASE("experiment commands name the missing run directory") {
  const std::string missing = (fs::temp_directory_path() / "anymorph_no_such_run").string();
  fs::remove_all(missing);
  for (const std::string& args :
       {"robustness --run " + missing, "attention --run " + missing + " --morph cheetah_2_back",
        "plot --runs " + missing, "render --morph cheetah_2_back --run " + missing}) {
    INFO(args);
    const Run r = run(args);
    CHECK(r.code == 1);
    CHECK_THAT(r.out,
               Catch::Contains("anymorph: error: run directory " + missing + " does not exist"));
  }
}

TEST_CASE("experiment commands name what an incomplete run directory lacks") {
  const fs::path d = fresh_dir("incomplete_run");
  anymorph::rl::write_text_file((d / "config.toml").string(),
                                anymorph::rl::config_to_toml(anymorph::rl::Td3Config{}));
  for (const std::string& args : {"robustness --run " + d.string(),
                                  "attention --run " + d.string() + " --morph cheetah_2_back",
                                  "render --morph cheetah_2_back --run " + d.string()}) {
    INFO(args);
    const Run r = run(args);
    CHECK(r.code == 1);
    CHECK_THAT(r.out, Catch::Contains("is not a complete run: " +
                                      (d / "actor.safetensors").string() + " is missing"));
  }
  const Run p = run("plot --runs " + d.string());
  CHECK(p.code == 1);
  CHECK_THAT(p.out,
             Catch::Contains("is not a complete run: " + (d / "log.csv").string() + " is missing"));
  // A seed directory holding a damaged checkpoint is not silently retrained over.
  const fs::path e = fresh_dir("incomplete_experiment");
  fs::create_directories(e / "anymorph" / "seed0");
  std::ofstream(e / "anymorph" / "seed0" / "checkpoint.bin") << "not a checkpoint";
  const Run x = run("experiment --task cheetahs --seeds 0 --steps 100 --out " + e.string());
  CHECK(x.code == 1);
  CHECK_THAT(x.out, Catch::Contains((e / "anymorph" / "seed0" / "checkpoint.bin").string()));
  const Run m = run("experiment --task cheetahs --models mlp --out " + e.string());
  CHECK(m.code == 1);
  CHECK_THAT(m.out, Catch::Contains("unknown model 'mlp' (known: anymorph, amorpheus, smp)"));
  const Run f = run("robustness --run " + e.string() + " --fractions 0,2");
  CHECK(f.code == 1);
}

TEST_CASE("on a real tiny run every command writes its pictures and numbers") {
  const fs::path d = fresh_dir("tiny_run");
  const std::string run_dir = (d / "run").string();
  const Run t =
      run("train --morphs cheetah_2_back,cheetah_3_front --preset tiny --steps 160 "
          "--start-steps 80 --max-episode-steps 20 --batch-size 8 --checkpoint-every 80 "
          "--replay-total 1000 --threads 1 --quiet --out " +
          run_dir);
  REQUIRE(t.code == 0);
  const Run r = run("robustness --run " + run_dir + " --fractions 0,0.5,1 --seeds 0,1 --threads 1");
  INFO(r.out);
  REQUIRE(r.code == 0);
  CHECK(is_png(run_dir + "/robustness_train.png"));
  std::ifstream csv(run_dir + "/robustness_train.csv");
  int rows = 0;
  for (std::string line; std::getline(csv, line);) ++rows;
  CHECK(rows == 1 + 2 * 2 * 3);  // header + morphs x seeds x fractions
  const Run a = run("attention --run " + run_dir + " --morph cheetah_3_front --out " +
                    (d / "att.png").string());
  INFO(a.out);
  REQUIRE(a.code == 0);
  CHECK(is_png(d / "att.png"));
  CHECK(fs::exists(d / "att.csv"));
  const Run p = run("plot --runs " + run_dir + " --threads 1 --out " + (d / "plots").string());
  INFO(p.out);
  REQUIRE(p.code == 0);
  CHECK(is_png(d / "plots" / "training_curves.png"));
  CHECK_THAT(p.out, Catch::Contains("no zero-shot bars"));  // --morphs runs have no test split
  const Run s = run("render --morph cheetah_3_front --run " + run_dir + " --frames 3 --out " +
                    (d / "strip.png").string());
  INFO(s.out);
  REQUIRE(s.code == 0);
  CHECK(is_png(d / "strip.png"));
  const Run n = run("render --morph cheetah_3_front --names --out " + (d / "pose.jpg").string());
  CHECK(n.code == 1);
  CHECK_THAT(n.out, Catch::Contains("must be a .png file"));
}

TEST_CASE("experiment trains every seed, then resumes them, and writes the summary tables") {
  const fs::path d = fresh_dir("tiny_experiment");
  const std::string args =
      "experiment --morphs cheetah_3_front --seeds 0,1 --steps 80 --preset tiny --start-steps 40 "
      "--max-episode-steps 20 --batch-size 8 --checkpoint-every 40 --replay-total 1000 "
      "--threads 1 --episodes 2 --fractions 0,0.5,1 --out " +
      d.string();
  const Run first = run(args);
  INFO(first.out);
  REQUIRE(first.code == 0);
  CHECK_THAT(first.out, Catch::Contains("anymorph seed 1: training"));
  for (const char* seed : {"seed0", "seed1"}) {
    CHECK(fs::exists(d / "anymorph" / seed / "actor.safetensors"));
    CHECK(fs::exists(d / "anymorph" / seed / "robustness_train.json"));
    CHECK(fs::exists(d / "anymorph" / seed / "eval_train_actor.json"));
    CHECK(!fs::exists(d / "anymorph" / seed / "eval_test_actor.json"));  // --morphs: no test split
  }
  // The random and zero policies once per task, on the training bodies (no held-out ones here).
  CHECK(fs::exists(d / "baselines" / "eval_train_random.json"));
  CHECK(fs::exists(d / "baselines" / "eval_train_zero.json"));
  CHECK(is_png(d / "plots" / "training_curves.png"));
  CHECK(is_png(d / "plots" / "robustness.png"));
  std::ifstream f(d / "summary.md");
  std::stringstream ss;
  ss << f.rdbuf();
  const std::string md = ss.str();
  CHECK_THAT(md, Catch::Contains("## Returns"));
  CHECK_THAT(md, Catch::Contains("| anymorph | 2 | 80 |"));
  CHECK_THAT(md, Catch::Contains("| zero | | | | "));
  CHECK_THAT(md, Catch::Contains("| anymorph | cross-attention |"));
  CHECK_THAT(md, Catch::Contains("| anymorph | 1 | 80 / 80 |"));
  CHECK_THAT(md, Catch::Contains("anymorph experiment --models anymorph --seeds 0,1 --steps 80"));
  CHECK_THAT(md, Catch::Contains("![plots/robustness.png](plots/robustness.png)"));
  const Run again = run(args);
  REQUIRE(again.code == 0);
  CHECK_THAT(again.out, Catch::Contains("anymorph seed 0: resuming"));
}

TEST_CASE("experiment cells run in separate invocations, stop at a time limit and continue") {
  const fs::path d = fresh_dir("cells_experiment");
  const std::string common =
      "experiment --morphs cheetah_3_front --steps 120 --preset tiny --start-steps 40 "
      "--max-episode-steps 20 --batch-size 8 --checkpoint-every 40 --replay-total 1000 "
      "--threads 1 --episodes 2 --no-robustness --out " +
      d.string();
  // A limit below one round's time: the cell stops after its first round, unevaluated.
  const Run cut = run(common + " --seeds 0 --max-minutes 0.00001");
  INFO(cut.out);
  REQUIRE(cut.code == 0);
  CHECK_THAT(cut.out, Catch::Contains("stopped at its time limit"));
  CHECK(fs::exists(d / "anymorph" / "seed0" / "checkpoint.bin"));
  CHECK(!fs::exists(d / "anymorph" / "seed0" / "eval_train_actor.json"));
  CHECK_THAT(slurp(d / "summary.md"), Catch::Contains("| 20 / 120 | "));
  CHECK_THAT(slurp(d / "summary.md"), Catch::Contains("in progress"));
  // Another cell in its own process; the summary covers both.
  const Run other = run(common + " --seeds 1");
  REQUIRE(other.code == 0);
  std::string md = slurp(d / "summary.md");
  CHECK_THAT(md, Catch::Contains("| anymorph | 1 | 120 |"));  // one finished seed
  CHECK_THAT(md, Catch::Contains("in progress"));
  // The same command continues the cut cell to its budget and evaluates it.
  const Run resumed = run(common + " --seeds 0");
  REQUIRE(resumed.code == 0);
  CHECK_THAT(resumed.out, Catch::Contains("anymorph seed 0: resuming"));
  CHECK(fs::exists(d / "anymorph" / "seed0" / "eval_train_actor.json"));
  md = slurp(d / "summary.md");
  CHECK_THAT(md, Catch::Contains("| anymorph | 2 | 120 |"));
  CHECK_THAT(md, !Catch::Contains("in progress"));
  CHECK_THAT(md, !Catch::Contains("## Robustness"));
}

TEST_CASE("experiment --summary-only rebuilds the summary from collected cells, training nothing") {
  const fs::path d = fresh_dir("summary_only_run"), kept = fresh_dir("summary_only_kept");
  const Run trained =
      run("experiment --morphs cheetah_3_front --models anymorph,amorpheus --seeds 0 --steps 80 "
          "--preset tiny --start-steps 40 --max-episode-steps 20 --batch-size 8 "
          "--checkpoint-every 40 --replay-total 1000 --threads 1 --episodes 2 --no-robustness "
          "--out " +
          d.string());
  INFO(trained.out);
  REQUIRE(trained.code == 0);
  // What bench/learning.sh collect keeps: the cells' small files and the baselines, no
  // checkpoint, no summary and no plots.
  fs::copy(d / "baselines", kept / "baselines");
  for (const char* model : {"anymorph", "amorpheus"})
    for (const char* f :
         {"config.toml", "config.json", "log.csv", "eval_train_actor.json", "actor.safetensors"}) {
      fs::create_directories(kept / model / "seed0");
      fs::copy_file(d / model / "seed0" / f, kept / model / "seed0" / f);
    }
  const Run summed = run("experiment --summary-only --threads 1 --out " + kept.string());
  INFO(summed.out);
  REQUIRE(summed.code == 0);
  CHECK_THAT(summed.out, Catch::Contains("2 cells under"));
  CHECK(!fs::exists(kept / "anymorph" / "seed0" / "checkpoint.bin"));  // nothing trained
  CHECK(is_png(kept / "plots" / "training_curves.png"));
  const std::string before = slurp(d / "summary.md"), after = slurp(kept / "summary.md");
  // The same tables as the experiment's own summary, both models' rows included.
  auto section = [](const std::string& md, const std::string& from, const std::string& to) {
    const auto i = md.find(from), j = md.find(to);
    return i == std::string::npos || j == std::string::npos ? std::string() : md.substr(i, j - i);
  };
  CHECK(section(after, "## Returns", "## Cells") == section(before, "## Returns", "## Cells"));
  CHECK_THAT(after, Catch::Contains("| anymorph | 0 | 80 / 80 |"));
  CHECK_THAT(after, Catch::Contains("| amorpheus | 0 | 80 / 80 |"));
  // One command per model, with the flags its cells were trained with.
  CHECK_THAT(after, Catch::Contains("--models anymorph --seeds 0 --steps 80 --critic smp"));
  CHECK_THAT(after, Catch::Contains("--models amorpheus --seeds 0 --steps 80"));
  CHECK_THAT(after, Catch::Contains("--no-robustness --out " + kept.string()));

  const fs::path empty = fresh_dir("summary_only_empty");
  const Run none = run("experiment --summary-only --out " + empty.string());
  CHECK(none.code == 1);
  CHECK_THAT(none.out, Catch::Contains("no cells under '" + empty.string() + "'"));
}

TEST_CASE("experiment refuses a --critic that none of its models would use") {
  const fs::path out = fresh_dir("experiment_critic");
  const Run r =
      run("experiment --task cheetahs --models amorpheus,smp --critic smp --steps 100 "
          "--out " +
          out.string());
  CHECK(r.code == 1);
  CHECK_THAT(r.out, Catch::Contains("--critic smp chooses the AnyMorph actor's critic, and "
                                    "--models has no anymorph"));
  CHECK(fs::is_empty(out));  // refused before any cell was started
}

TEST_CASE("experiment --validation evaluates the last and the best-on-validation actor") {
  const fs::path d = fresh_dir("validation_experiment");
  const std::string args =
      "experiment --morphs walker_2_main,walker_3_main --validation walker_3_main "
      "--validation-every 40 --seeds 0 --steps 120 --preset tiny --start-steps 40 "
      "--max-episode-steps 20 --batch-size 8 --checkpoint-every 40 --replay-total 1000 "
      "--threads 1 --episodes 2 --no-robustness --out " +
      d.string();
  const Run r = run(args);
  INFO(r.out);
  REQUIRE(r.code == 0);
  const fs::path cell = d / "anymorph" / "seed0";
  for (const char* f :
       {"validation.csv", "actor_best_val.safetensors", "eval_validation_actor.json",
        "eval_validation_best_val.json", "eval_train_best_val.json"})
    CHECK(fs::exists(cell / f));
  // The training split is what was trained on: the validation body is not in it.
  CHECK_THAT(slurp(cell / "eval_train_actor.json"), !Catch::Contains("walker_3_main"));
  CHECK_THAT(slurp(cell / "eval_validation_actor.json"), Catch::Contains("walker_3_main"));
  const std::string md = slurp(d / "summary.md");
  CHECK_THAT(md, Catch::Contains("## Early stopping on the validation bodies"));
  CHECK_THAT(md, Catch::Contains("Validation bodies (held out of training, not of the "
                                 "benchmark's held-out split): walker_3_main."));
  CHECK_THAT(md, Catch::Contains("| anymorph | mean | |"));
  CHECK_THAT(md, Catch::Contains("--validation walker_3_main --validation-every 40"));
  // A validation cell whose best actor went missing is an error that names the file.
  fs::remove(cell / "actor_best_val.safetensors");
  fs::remove(cell / "eval_validation_best_val.json");
  const Run again = run(args);
  CHECK(again.code != 0);
  CHECK_THAT(again.out, Catch::Contains("actor_best_val.safetensors"));
}
