#include "rl/reproduce.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <stdexcept>

#include "rl/run_io.h"
#include "rl/trainer.h"

namespace anymorph::rl {

namespace fs = std::filesystem;

namespace {

bool is_timing(const std::string& column) {
  return column == "env_steps_per_s" || column == "updates_per_s" || column == "wall_s";
}

// The log's own text of a value (it writes %.6g), so that a difference reads as in the file.
std::string as_logged(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

}  // namespace

LogMatch compare_logs(const std::string& run_log, const std::string& rerun_log, CutShort cut) {
  const LogTable a = read_log(run_log);
  const LogTable b = read_log(rerun_log);
  if (a.header != b.header)
    throw std::runtime_error(rerun_log + " does not have the columns of " + run_log +
                             " (other bodies or another build's log format)");
  LogMatch m;
  // The rows each log holds, less the last one of a log cut short.
  auto usable = [](const LogTable& t, bool cut_here) {
    return cut_here && !t.rows.empty() ? t.rows.size() - 1 : t.rows.size();
  };
  const size_t rows = std::min(usable(a, cut == CutShort::run), usable(b, cut == CutShort::rerun));
  m.rows_compared = int(rows);
  if (rows > 0) m.last_step = int64_t(a.rows[rows - 1][0]);
  for (size_t r = 0; r < rows; ++r) {
    for (size_t c = 0; c < a.header.size(); ++c) {
      const double x = a.rows[r][c], y = b.rows[r][c];
      if (is_timing(a.header[c]) || x == y || (std::isnan(x) && std::isnan(y))) continue;
      m.departs_at = int(r) + 1;
      m.step = int64_t(a.rows[r][0]);
      m.column = a.header[c];
      m.run_value = as_logged(x);
      m.rerun_value = as_logged(y);
      return m;
    }
  }
  return m;
}

LogMatch compare_runs(const std::string& run_dir, const std::string& rerun_dir) {
  const Td3Config run = read_run_config(run_dir), rerun = read_run_config(rerun_dir);
  if (rerun.seed != run.seed || rerun.threads != run.threads || rerun.model != run.model)
    throw std::invalid_argument(rerun_dir + " is not a rerun of " + run_dir +
                                ": its seed, threads or model differ");
  const std::string run_log = run_dir + "/log.csv", rerun_log = rerun_dir + "/log.csv";
  const CutShort cut = rerun.total_steps < run.total_steps   ? CutShort::rerun
                       : run.total_steps < rerun.total_steps ? CutShort::run
                                                             : CutShort::none;
  const LogMatch m = compare_logs(run_log, rerun_log, cut);
  if (m.rows_compared == 0)
    throw std::runtime_error(run_log + " and " + rerun_log + " have no row in common to compare");
  return m;
}

int64_t default_reproduce_steps(const std::string& run_dir) {
  const LogTable log = read_log(run_dir + "/log.csv");
  if (log.rows.empty()) throw std::runtime_error(run_dir + "/log.csv has no rows to compare");
  int64_t last = int64_t(log.rows.front()[0]);
  for (const auto& row : log.rows)
    if (int64_t(row[0]) <= kReproduceSteps) last = std::max(last, int64_t(row[0]));
  return last + 1;
}

LogMatch reproduce_run(const std::string& run_dir, int64_t steps, const std::string& keep_dir) {
  if (steps < 0) throw std::invalid_argument("reproduce: --steps must not be negative");
  if (steps == 0) steps = default_reproduce_steps(run_dir);
  Td3Config cfg = read_run_config(run_dir);
  cfg.total_steps = std::min<int64_t>(steps, cfg.total_steps);
  // The rerun's directory: the caller's, new, or a temporary one that goes however the check ends.
  struct Scratch {
    fs::path path;
    bool owned = false;
    ~Scratch() {
      std::error_code ec;
      if (owned) fs::remove_all(path, ec);
    }
  } scratch;
  if (keep_dir.empty()) {
    // Unique to the process and the call: checks may run side by side (processes, Python threads).
    scratch.path = fs::temp_directory_path() / ("anymorph-reproduce-" + std::to_string(::getpid()) +
                                                "-" + std::to_string(std::random_device{}()));
    fs::remove_all(scratch.path);
    scratch.owned = true;
  } else {
    scratch.path = keep_dir;
    if (fs::exists(scratch.path / "log.csv"))
      throw std::invalid_argument("reproduce: " + keep_dir +
                                  " already holds a log.csv: give a new directory");
  }
  TrainOptions opt;
  opt.out_dir = scratch.path.string();
  opt.quiet = true;
  train(cfg, opt);
  return compare_runs(run_dir, opt.out_dir);
}

}  // namespace anymorph::rl
