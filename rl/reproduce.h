// Checks that this build reproduces a finished or committed run: its config is trained again for
// the first steps, and the new log.csv is compared with the run's row for row.
#pragma once

#include <cstdint>
#include <string>

namespace anymorph::rl {

// Where two training logs first differ. Timing columns (rates, wall time) are not compared: they
// change with the machine, not with the arithmetic.
struct LogMatch {
  int rows_compared = 0;  // rows present in both logs
  int departs_at = 0;     // 1-based data row of the first difference; 0 when every row agrees
  int64_t step = 0;       // that row's step
  int64_t last_step = 0;  // the step of the last row compared
  std::string column, run_value, rerun_value;
};

// Which of two logs stopped at a smaller budget, which cut its last round (and row) short.
enum class CutShort { none, run, rerun };

// Compares the rows both logs hold, the cut-short log's last row left out. Logs of different
// bodies (different headers) are an error that names both files.
LogMatch compare_logs(const std::string& run_log, const std::string& rerun_log,
                      CutShort cut = CutShort::none);

// Compares the logs of a run and of a rerun of its config (same seed, threads and model) with
// any budget: the smaller budget cuts its run's last round short, so that row is left out.
// Lets a rerun made by another build be checked against the run. No row to compare is an error.
LogMatch compare_runs(const std::string& run_dir, const std::string& rerun_dir);

// How far a check trains by default: the run's rows within this many steps, and its first row
// at least (a round of the 25-body tasks alone is some 25,000 steps).
inline constexpr int64_t kReproduceSteps = 8000;

// The default budget of a check of `run_dir`: one step past the last row of its log at or before
// kReproduceSteps, or past its first row when that comes later, so that the rerun's round after
// it is cut at once.
int64_t default_reproduce_steps(const std::string& run_dir);

// Trains `run_dir`'s config.toml for `steps` environment steps (at most the run's budget; 0: the
// default above), with the run's thread count and seed, and compares the runs (compare_runs). The
// rerun goes to `keep_dir`, which must not hold a log yet, or to a temporary directory, removed.
LogMatch reproduce_run(const std::string& run_dir, int64_t steps, const std::string& keep_dir = "");

}  // namespace anymorph::rl
