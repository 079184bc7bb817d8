// The learning table across tasks: the ordering checks on hand-made cells, and the page the real
// binary writes over experiment directories.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "cli_run.h"
#include "core/build_info.h"
#include "rl/results_page.h"
#include "test_dirs.h"

namespace fs = std::filesystem;
using anymorph::rl::CellRun;
using anymorph::rl::TaskCells;

namespace {

// Finished cells of one model with the given per-seed training and zero-shot returns.
void add_cells(TaskCells& t, const std::string& model, const std::vector<double>& train,
               const std::vector<double>& test) {
  for (std::size_t s = 0; s < train.size(); ++s) {
    CellRun c;
    c.model = model;
    c.seed = s;
    c.finished = true;
    c.env_steps = c.total_steps = 1000;
    c.wall_s = 1800;
    c.train.present = true;
    c.train.overall = train[s];
    if (s < test.size()) {
      c.test.present = true;
      c.test.overall = test[s];
    }
    t.cells.push_back(c);
  }
}

TaskCells with_baselines(double random_test, double zero_test) {
  TaskCells t;
  t.task = "cheetahs";
  t.baselines.test_random.present = t.baselines.test_zero.present = true;
  t.baselines.test_random.overall = random_test;
  t.baselines.test_zero.overall = zero_test;
  return t;
}

}  // namespace

TEST_CASE("ordering: zero-shot needs the lower bound above random and zero, over two seeds") {
  TaskCells t = with_baselines(-200, 0);
  add_cells(t, "anymorph", {100, 110, 120}, {50, 60, 70});  // 60 +- 24.8
  auto k = anymorph::rl::ordering_check(t);
  CHECK(k.zero_shot_known);
  CHECK(k.zero_shot_above);
  t.baselines.test_zero.overall = 40;  // above the lower bound 35.2, below the mean
  CHECK_FALSE(anymorph::rl::ordering_check(t).zero_shot_above);
  // One seed has no interval.
  TaskCells one = with_baselines(-200, 0);
  add_cells(one, "anymorph", {100}, {500});
  CHECK_FALSE(anymorph::rl::ordering_check(one).zero_shot_known);
  // No baseline: the training comparison is unknown.
  CHECK_FALSE(k.training_known);
}

TEST_CASE("ordering: training return against the better baseline is ahead, level or behind") {
  TaskCells t = with_baselines(-200, 0);
  add_cells(t, "anymorph", {100, 110, 120}, {});
  add_cells(t, "amorpheus", {50, 60, 70}, {});
  add_cells(t, "smp", {200, 210, 220}, {});
  auto k = anymorph::rl::ordering_check(t);
  REQUIRE(k.training_known);
  CHECK(k.best_baseline == "smp");
  CHECK(k.training_gap == Approx(-100));
  CHECK(k.training_verdict == "behind");  // 110 +- 24.8 against 210 +- 24.8
  CHECK(k.training_intervals);
  CHECK(k.training_gap_percent == Approx(-100.0 / 210 * 100));
  // No percentage of a baseline that does not beat the zero policy's training return.
  t.baselines.train_zero.present = true;
  t.baselines.train_zero.overall = 250;
  CHECK(std::isnan(anymorph::rl::ordering_check(t).training_gap_percent));
  t.baselines.train_zero.overall = 0;
  CHECK(anymorph::rl::ordering_check(t).training_gap_percent == Approx(-100.0 / 210 * 100));
  TaskCells level = with_baselines(-200, 0);
  add_cells(level, "anymorph", {100, 110, 120}, {});
  add_cells(level, "smp", {120, 140, 160}, {});  // 140 +- 49.7 overlaps
  CHECK(anymorph::rl::ordering_check(level).training_verdict == "level");
  TaskCells ahead = with_baselines(-200, 0);
  add_cells(ahead, "anymorph", {300}, {});
  add_cells(ahead, "amorpheus", {200, 210}, {});
  const auto a = anymorph::rl::ordering_check(ahead);
  CHECK(a.training_verdict == "ahead");
  CHECK(a.best_baseline == "amorpheus");
  CHECK(a.training_gap == Approx(95));
  CHECK_FALSE(a.training_intervals);  // AnyMorph has one seed
}

TEST_CASE("results: one page over every task directory, and clear errors without cells") {
  const fs::path root = anymorph::test::fresh_dir("results_page");
  fs::create_directories(root / "cheetahs");
  const std::string args =
      "experiment --morphs cheetah_3_front --steps 40 --preset tiny --start-steps 20 "
      "--max-episode-steps 20 --batch-size 8 --replay-total 1000 --threads 1 --episodes 1 "
      "--no-robustness --quiet --seeds 0,1 --models anymorph,smp --out " +
      (root / "cheetahs").string();
  const auto e = anymorph::test::run(args);
  INFO(e.out);
  REQUIRE(e.code == 0);
  fs::create_directories(root / "notes");  // a directory without cells is not a task
  const auto r = anymorph::test::run("results --root " + root.string());
  INFO(r.out);
  REQUIRE(r.code == 0);
  CHECK_THAT(r.out, Catch::Contains("1 tasks, 4 cells under"));
  const std::string md = anymorph::test::slurp(root / "results.md");
  // Each task links its own summary.md.
  CHECK_THAT(md, Catch::Contains("| [cheetahs](cheetahs/summary.md) | anymorph | 2 of 2 | 40 |"));
  CHECK_THAT(md, Catch::Contains("| [cheetahs](cheetahs/summary.md) | smp | 2 of 2 | 40 |"));
  CHECK_THAT(md, Catch::Contains("| [cheetahs](cheetahs/summary.md) | zero | | | | "));
  CHECK_THAT(md, Catch::Contains("| cheetahs | no held-out bodies | "));
  CHECK_THAT(md, Catch::Contains(" against smp"));
  CHECK_THAT(md, Catch::Contains("4 cells, 4 finished"));
  CHECK_THAT(md, Catch::Contains("anymorph experiment --models smp --seeds 0,1 --steps 40 "));
  CHECK_THAT(md, Catch::Contains("--out OUT/cheetahs"));
  CHECK_THAT(md, !Catch::Contains("| notes "));
  // The two overview charts lie beside the page, which shows them first.
  CHECK(fs::file_size(root / "training_return.png") > 1000);
  CHECK_FALSE(fs::exists(root / "zero_shot_return.png"));  // --morphs runs have no held-out bodies
  CHECK_THAT(md, Catch::Contains("![training_return.png](training_return.png)"));
  // Every task x model x seed has its own row.
  CHECK_THAT(md, Catch::Contains("| cheetahs | anymorph | 1 | finished | "));
  CHECK_THAT(md, Catch::Contains("| cheetahs | smp | 0 | finished | "));
  // Each row names the build that trained it (sessions.csv), or says that none was recorded.
  const std::string commit = anymorph::core::source_commit();
  const std::string build = commit.substr(0, std::min<size_t>(7, commit.find(' '))) +
                            (commit.find("uncommitted") != std::string::npos ? "+" : "");
  CHECK_THAT(md, Catch::Contains(" | " + build + " |\n"));
  fs::remove(root / "cheetahs" / "smp" / "seed1" / "sessions.csv");
  REQUIRE(anymorph::test::run("results --root " + root.string()).code == 0);
  CHECK_THAT(anymorph::test::slurp(root / "results.md"), Catch::Contains(" | not recorded |\n"));

  // A task's notes.md gives the ordering its evidence: the first paragraph, on one line.
  {
    std::ofstream notes(root / "cheetahs" / "notes.md");
    notes << "# Cheetahs\n\nThe gap is seed variance:\nseed 1 | falls.\n\nNot this.\n";
  }
  REQUIRE(anymorph::test::run("results --root " + root.string()).code == 0);
  const std::string with_notes = anymorph::test::slurp(root / "results.md");
  CHECK_THAT(with_notes, Catch::Contains(" | The gap is seed variance: seed 1 / falls. "
                                         "([notes](cheetahs/notes.md)) |"));
  CHECK_THAT(with_notes, !Catch::Contains("Not this."));

  const fs::path empty = anymorph::test::fresh_dir("results_page_empty");
  fs::create_directories(empty / "cheetahs");
  const auto none = anymorph::test::run("results --root " + empty.string());
  CHECK(none.code == 1);
  CHECK_THAT(none.out, Catch::Contains("no experiment cells under '" + empty.string() + "'"));
  const auto missing = anymorph::test::run("results --root " + (empty / "nope").string());
  CHECK(missing.code == 1);
  CHECK_THAT(missing.out, Catch::Contains("is not a directory"));
}
