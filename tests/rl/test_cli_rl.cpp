// The real binary: train -> eval (train and held-out splits) -> act on a body generated after
// training; and the errors a user sees for missing or incomplete runs.

#include <array>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "cli_run.h"
#include "rl/reproduce.h"
#include "rl/run_io.h"
#include "test_dirs.h"

using anymorph::test::run;
using anymorph::test::Run;

namespace fs = std::filesystem;

TEST_CASE("train then evaluate then act on a body made after training") {
  const fs::path dir = anymorph::test::fresh_dir("cli_rl");
  const std::string runp = (dir / "run").string();
  Run t =
      run("train --task cheetahs --morphs cheetah_2_back,cheetah_3_front --preset tiny --steps 200"
          " --start-steps 100 --max-episode-steps 50 --batch-size 8 --threads 1 --quiet --out " +
          runp);
  INFO(t.out);
  REQUIRE(t.code == 0);
  // --morphs runs have no task test split: say so.
  Run bad_split = run("eval --run " + runp + " --split test");
  CHECK(bad_split.code != 0);
  CHECK_THAT(bad_split.out, Catch::Contains("no test split"));

  Run e = run("eval --run " + runp + " --split train --episodes 2 --json");
  INFO(e.out);
  REQUIRE(e.code == 0);
  CHECK_THAT(e.out, Catch::Contains("\"morph\":\"cheetah_2_back\""));
  CHECK_THAT(e.out, Catch::Contains("\"morph\":\"cheetah_3_front\""));
  CHECK(fs::exists(dir / "run" / "eval_train_actor.json"));
  // With --out the evaluation goes there, and the run's own record is left as it was.
  const std::string record = anymorph::test::slurp(dir / "run" / "eval_train_actor.json");
  Run one = run("eval --run " + runp + " --split train --episodes 1 --seed 7 --out " +
                (dir / "one.json").string());
  REQUIRE(one.code == 0);
  CHECK(anymorph::test::slurp(dir / "run" / "eval_train_actor.json") == record);
  CHECK_THAT(anymorph::test::slurp(dir / "one.json"),
             Catch::Contains("\"morph\":\"cheetah_2_back\""));
  // Evaluation runs the benchmark's 1000-step episodes, not the 50 the run trained with
  // (a still cheetah never terminates).
  Run z = run("eval --run " + runp + " --split train --policy zero --episodes 1 --json");
  REQUIRE(z.code == 0);
  CHECK_THAT(z.out, Catch::Contains("\"lengths\":[1000]"));
  Run z50 = run("eval --run " + runp +
                " --split train --policy zero --episodes 1 --json "
                "--max-episode-steps 50");
  REQUIRE(z50.code == 0);
  CHECK_THAT(z50.out, Catch::Contains("\"lengths\":[50]"));

  // Exported weights on a task's held-out bodies, beside the random and zero policies.
  const std::string weights = runp + "/actor.safetensors";
  Run all = run("eval --weights " + weights +
                " --task cheetahs --split test --policy all "
                "--episodes 2 --max-episode-steps 30 --out " +
                (dir / "all.json").string());
  INFO(all.out);
  REQUIRE(all.code == 0);
  for (const char* m : {"cheetah_3_balanced", "cheetah_5_back", "cheetah_6_front", "all episodes"})
    CHECK_THAT(all.out, Catch::Contains(m));
  const std::string all_json = anymorph::test::slurp(dir / "all.json");
  CHECK_THAT(all_json, Catch::StartsWith("{\"policies\":{\"actor\":{"));
  CHECK_THAT(all_json, Catch::Contains("\"summary\":{\"actor\":{\"mean\":"));
  CHECK_THAT(all_json, Catch::Contains("\"random\":{\"mean\":"));
  CHECK_THAT(all_json, Catch::Contains("\"zero\":{\"mean\":"));
  CHECK_THAT(all_json, Catch::Contains("\"lengths\":[30,30]"));
  Run no_bodies = run("eval --weights " + weights);
  CHECK(no_bodies.code != 0);
  CHECK_THAT(no_bodies.out, Catch::Contains("needs --task T (with --split) or --morphs"));
  Run both = run("eval --weights " + weights + " --run " + runp + " --task cheetahs");
  CHECK(both.code != 0);
  CHECK_THAT(both.out, Catch::Contains("excludes"));

  // A variant nobody trained on, written as MJCF, then driven by the exported actor.
  Run g =
      run("morph generate --template cheetah_7_full --prune fthigh --prune bfoot --name "
          "new_cheetah --out " +
          (dir / "gen").string());
  INFO(g.out);
  REQUIRE(g.code == 0);
  fs::path xml;
  for (auto& f : fs::directory_iterator(dir / "gen"))
    if (f.path().extension() == ".xml") xml = f.path();
  REQUIRE(!xml.empty());
  Run a = run("act --weights " + runp + "/actor.safetensors --morph " + xml.string() +
              " --episodes 1 --json");
  INFO(a.out);
  REQUIRE(a.code == 0);
  CHECK_THAT(a.out, Catch::Contains("\"morph\":\"new_cheetah\""));
  fs::remove_all(dir);
}

TEST_CASE("eval and resume fail clearly on missing or incomplete run directories") {
  const fs::path dir = anymorph::test::fresh_dir("cli_rl_bad");
  Run a = run("eval --run " + (dir / "nope").string());
  CHECK(a.code != 0);
  CHECK_THAT(a.out, Catch::Contains("does not exist"));
  fs::create_directories(dir / "empty");
  Run b = run("eval --run " + (dir / "empty").string());
  CHECK(b.code != 0);
  CHECK_THAT(b.out, Catch::Contains("config.toml is missing"));
  Run c = run("train --resume --out " + (dir / "empty").string());
  CHECK(c.code != 0);
  CHECK_THAT(c.out, Catch::Contains("config.toml is missing"));
  std::ofstream(dir / "actor.safetensors") << "weights";
  Run w = run("eval --run " + (dir / "actor.safetensors").string());
  CHECK(w.code != 0);
  CHECK_THAT(w.out, Catch::Contains("is a file, not a run directory"));
  Run d = run("train --task no_such_task --steps 10 --out " + (dir / "x").string());
  CHECK(d.code != 0);
  CHECK_THAT(d.out, Catch::Contains("no_such_task"));
  fs::remove_all(dir);
}

TEST_CASE("train rejects non-finite and out-of-range settings, naming the flag, before it starts") {
  const fs::path dir = anymorph::test::fresh_dir("cli_rl_settings");
  // A NaN learning rate once passed as "negative: the paper's" and trained at 5e-5.
  const std::pair<std::string, std::string> bad[] = {
      {"--lr nan", "--lr (lr in config.toml) must be finite, not nan"},
      {"--tau 5", "--tau (tau in config.toml) must be in (0, 1], not 5"},
      {"--discount 1.5", "--discount"},
      {"--expl-noise -1", "--expl-noise"},
      {"--policy-noise inf", "--policy-noise"},
      {"--start-steps -3", "--start-steps (start_steps in config.toml)"},
      {"--replay-total 0", "--replay-total"},
      {"--checkpoint-every 0", "--checkpoint-every"},
      {"--batch-size 0", "--batch-size (batch_size in config.toml) must be positive, not 0"},
      {"--max-minutes -1", "--max-minutes must be 0 (no limit) or more, not -1"},
      {"--max-minutes nan", "--max-minutes must be 0 (no limit) or more, not nan"},
  };
  for (const auto& [flags, message] : bad) {
    const fs::path out = dir / "run";
    Run r = run("train --task cheetahs --steps 20 --threads 1 --quiet " + flags + " --out " +
                out.string());
    INFO(flags << ": " << r.out);
    CHECK(r.code != 0);
    CHECK_THAT(r.out, Catch::Contains(message));
    CHECK_FALSE(fs::exists(out / "log.csv"));
  }
  fs::remove_all(dir);
}

TEST_CASE("eval and experiment reject out-of-range settings, naming the flag and its bounds") {
  const fs::path dir = anymorph::test::fresh_dir("cli_rl_eval_settings");
  // Readable bounds, not CLI11's PositiveNumber, whose message spells out DBL_MAX.
  Run m = run("eval --weights nope.safetensors --morphs cheetah_7_full --max-episode-steps 0");
  CHECK(m.code != 0);
  CHECK_THAT(m.out, Catch::Contains("not in range 1 to 1000000000") && !Catch::Contains("17976"));
  Run e =
      run("experiment --task cheetahs --models anymorph --seeds 0 --steps 20 --max-minutes nan "
          "--out " +
          (dir / "exp").string());
  CHECK(e.code != 0);
  CHECK_THAT(e.out, Catch::Contains("--max-minutes must be 0 (no limit) or more"));
  fs::remove_all(dir);
}

TEST_CASE("the training defaults run, resume and keep finite losses on one body") {
  // Every setting at its default (small preset, SMP's critic, interleaved, lr 3e-4) except the
  // budget and the episode limit, so that the run has rounds to resume between.
  const fs::path dir = anymorph::test::fresh_dir("cli_defaults");
  const std::string runp = (dir / "run").string();
  Run t =
      run("train --morphs cheetah_7_full --steps 200 --max-episode-steps 100 --threads 1 "
          "--quiet --out " +
          runp);
  INFO(t.out);
  REQUIRE(t.code == 0);
  const std::string cfg = anymorph::test::slurp(dir / "run" / "config.toml");
  CHECK_THAT(cfg, Catch::Contains("critic = \"smp\""));  // "auto", resolved
  CHECK_THAT(cfg, Catch::Contains("preset = \"small\""));
  Run r = run("train --resume --steps 300 --quiet --out " + runp);
  INFO(r.out);
  REQUIRE(r.code == 0);
  CHECK_THAT(r.out, Catch::Contains("trained 300 environment steps"));
  const anymorph::rl::LogTable log = anymorph::rl::read_log((dir / "run" / "log.csv").string());
  const int loss = log.column("critic_loss");
  REQUIRE(loss >= 0);
  for (const auto& row : log.rows) {
    CHECK(std::isfinite(row[loss]));
    CHECK(row[loss] > 0);
  }
  const int rows = int(log.rows.size());
  CHECK(rows == 3);
  fs::remove_all(dir);
}

namespace {

// `path` with one field of one data row (1-based) replaced.
void set_log_field(const fs::path& path, int row, const std::string& column,
                   const std::string& value) {
  std::stringstream in(anymorph::test::slurp(path));
  std::string line, out;
  std::vector<std::string> header;
  for (int r = 0; std::getline(in, line); ++r) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) cells.push_back(c);
    if (r == 0) header = cells;
    if (r == row)
      for (size_t c = 0; c < header.size(); ++c)
        if (header[c] == column) cells[c] = value;
    for (size_t c = 0; c < cells.size(); ++c) out += (c ? "," : "") + cells[c];
    out += '\n';
  }
  std::ofstream(path) << out;
}

}  // namespace

TEST_CASE("reproduce retrains a run's first steps and finds where its log departs") {
  const fs::path dir = anymorph::test::fresh_dir("cli_reproduce");
  const std::string runp = (dir / "run").string();
  Run t =
      run("train --task cheetahs --morphs cheetah_2_back,cheetah_3_front --preset tiny --steps 400"
          " --start-steps 100 --max-episode-steps 50 --batch-size 8 --threads 1 --quiet --out " +
          runp);
  REQUIRE(t.code == 0);
  const fs::path log = dir / "run" / "log.csv";
  REQUIRE(anymorph::rl::read_log(log.string()).rows.size() >= 3);

  // This build gives the same log, also when kept in a directory of the user's.
  Run same = run("reproduce --run " + runp + " --steps 400 --out " + (dir / "again").string());
  INFO(same.out);
  REQUIRE(same.code == 0);
  CHECK_THAT(same.out, Catch::Contains("reproduced"));
  CHECK(fs::exists(dir / "again" / "log.csv"));
  // By default the check trains the rows of the first 8,000 steps: here the whole run.
  Run whole = run("reproduce --run " + runp);
  INFO(whole.out);
  CHECK(whole.code == 0);
  CHECK_THAT(whole.out, Catch::Contains("agrees in all 4 rows compared, up to step 400"));
  // A shorter rerun cuts its last round short at the budget; the rounds before it still agree.
  Run shorter = run("reproduce --run " + runp + " --steps 250");
  INFO(shorter.out);
  CHECK(shorter.code == 0);
  Run reused = run("reproduce --run " + runp + " --out " + (dir / "again").string());
  CHECK(reused.code != 0);
  CHECK_THAT(reused.out, Catch::Contains("already holds a log.csv"));

  // Timings are not compared; a changed loss is found at its row and column.
  set_log_field(log, 2, "wall_s", "12345");
  CHECK(run("reproduce --run " + runp + " --steps 400").code == 0);
  set_log_field(log, 2, "critic_loss", "7.5");
  Run departs = run("reproduce --run " + runp + " --steps 400");
  INFO(departs.out);
  CHECK(departs.code != 0);
  CHECK_THAT(departs.out, Catch::Contains("departs at row 2"));
  CHECK_THAT(departs.out, Catch::Contains("critic_loss"));
  CHECK_THAT(departs.out, Catch::Contains("against the run's 7.5"));
  // The departure names the builds: here this build trained the run, so the log changed.
  CHECK_THAT(departs.out, Catch::Contains("this build ("));
  CHECK_THAT(departs.out, Catch::Contains("trained the run too"));
  const fs::path sessions = dir / "run" / "sessions.csv";
  const std::string record = anymorph::test::slurp(sessions);
  {
    std::ofstream f(sessions);
    f << "start_step,commit,started_utc\n0,0123456789abcdef0123456789abcdef01234567,"
         "2026-12-24T00:00:00Z\n";
  }
  Run other_build = run("reproduce --run " + runp + " --steps 400");
  INFO(other_build.out);
  CHECK(other_build.code != 0);
  CHECK_THAT(other_build.out, Catch::Contains("the run was trained by build 0123456 and this "
                                              "build is"));
  fs::remove(sessions);
  Run unrecorded = run("reproduce --run " + runp + " --steps 400");
  CHECK_THAT(unrecorded.out, Catch::Contains("does not record the build that trained it"));
  {
    std::ofstream f(sessions);
    f << record;
  }

  // A rerun made elsewhere (by any build) is compared as it is, its cut-short last row aside.
  const std::string rerun = (dir / "rerun").string();
  REQUIRE(run("train --config " + runp + "/config.toml --steps 250 --quiet --out " + rerun).code ==
          0);
  Run against = run("reproduce --run " + runp + " --against " + rerun);
  INFO(against.out);
  CHECK(against.code != 0);  // the run's log still holds the changed loss
  CHECK_THAT(against.out, Catch::Contains("departs at row 2"));
  CHECK_THAT(against.out, Catch::Contains("the rerun's build ("));
  Run rerun_itself = run("reproduce --run " + rerun + " --against " + (dir / "again").string());
  INFO(rerun_itself.out);
  CHECK(rerun_itself.code == 0);
  CHECK_THAT(rerun_itself.out, Catch::Contains("agrees in all 2 rows compared, up to step 200"));
  Run seed = run("train --config " + runp + "/config.toml --steps 100 --seed 5 --quiet --out " +
                 (dir / "seed5").string());
  REQUIRE(seed.code == 0);
  Run not_rerun = run("reproduce --run " + runp + " --against " + (dir / "seed5").string());
  CHECK(not_rerun.code != 0);
  CHECK_THAT(not_rerun.out, Catch::Contains("is not a rerun of"));
  CHECK(run("reproduce --run " + runp + " --against " + rerun + " --steps 100").code != 0);

  // Logs of other bodies cannot be compared: a clear error names the files.
  Run other =
      run("train --task cheetahs --morphs cheetah_2_back --preset tiny --steps 200"
          " --start-steps 100 --max-episode-steps 50 --batch-size 8 --threads 1 --quiet"
          " --out " +
          (dir / "other").string());
  REQUIRE(other.code == 0);
  CHECK_THROWS_WITH(anymorph::rl::compare_logs(log.string(), (dir / "other" / "log.csv").string()),
                    Catch::Contains("does not have the columns of"));
  CHECK(run("reproduce --run " + (dir / "missing").string()).code != 0);
  fs::remove_all(dir);
}

TEST_CASE("reproduce's default budget covers the first 8,000 steps, and the first row at least") {
  const fs::path dir = anymorph::test::fresh_dir("reproduce_budget");
  fs::create_directories(dir);
  auto budget = [&](const std::string& steps) {
    std::ofstream(dir / "log.csv") << "step,mean_return\n" << steps;
    return anymorph::rl::default_reproduce_steps(dir.string());
  };
  // One step past the last row within 8,000 steps: the round after it is cut at once.
  CHECK(budget("3000,1\n7000,2\n11000,3\n") == 7001);
  CHECK(budget("8000,1\n16000,2\n") == 8001);
  // A first round longer than that (the 25-body tasks): its row and no more.
  CHECK(budget("24000,1\n48000,2\n") == 24001);
  std::ofstream(dir / "log.csv") << "step,mean_return\n";
  CHECK_THROWS_WITH(anymorph::rl::default_reproduce_steps(dir.string()),
                    Catch::Contains("has no rows to compare"));
  fs::remove_all(dir);
}
