// The learning table across tasks: every experiment directory under a root (ROOT/<task>/, as
// `anymorph experiment` writes it) read back into one page with a row per task x model, the
// random and zero policies beside them, the cost, and the paper's ordering checked per task.
#pragma once

#include <string>
#include <vector>

#include "rl/experiment.h"
#include "rl/stats.h"

namespace anymorph::rl {

// One task's experiment directory, read back.
struct TaskCells {
  std::string task;  // the directory's name
  std::string dir;
  std::vector<CellRun> cells;
  Baselines baselines;
  // The first paragraph of <dir>/notes.md, on one line: what the evidence says about the task's
  // ordering, written by whoever ran it (empty without the file).
  std::string notes;
};

// One model's row of a task: statistics over its finished seeds.
struct ModelRow {
  std::string model;
  int cells = 0, finished = 0;
  int64_t env_steps = 0;    // the most any finished seed reached
  double wall_h_mean = 0;   // per finished seed
  double wall_h_total = 0;  // every cell, finished or not: what the row has cost so far
  MeanCI train, test;       // over finished seeds of the split's mean return
};

// Every directory directly under `root` that holds cells, benchmark tasks first in their
// order, then the rest by name. A root without any is an error naming it.
std::vector<TaskCells> collect_tasks(const std::string& root);

ModelRow model_row(const TaskCells& t, const std::string& model);

// The paper's ordering on one task (ANYMORPH.md's goal): zero-shot above random and zero with
// the CI over seeds excluding both, and training return against the better baseline.
struct OrderingCheck {
  bool zero_shot_known = false;  // AnyMorph has >= 2 finished seeds and the task a test split
  bool zero_shot_above = false;  // lower CI bound above both the random and zero means
  bool training_known = false;   // AnyMorph and at least one baseline have finished seeds
  std::string best_baseline;
  double training_gap = 0;  // AnyMorph minus the better baseline, training return
  // training_gap as a percentage of the baseline's mean; NaN where that baseline does not score
  // above the random and the zero policy, since a percentage of a near-zero base says nothing.
  double training_gap_percent = 0;
  std::string training_verdict;     // "ahead", "level" (intervals overlap) or "behind"
  bool training_intervals = false;  // both sides have >= 2 seeds, so "level" could be told
};
OrderingCheck ordering_check(const TaskCells& t);

// The page: returns per task x model, every cell, the ordering (with each task's notes), the
// cost, and the command that reproduces each row.
std::string results_page(const std::vector<TaskCells>& tasks, const std::string& title);

}  // namespace anymorph::rl
