// The eight multi-morphology tasks of the benchmark (docs/benchmark.md, Tasks), train / held-out.
#pragma once

#include <string>
#include <vector>

#include "morphologies/error.h"

namespace anymorph::morph {

struct Task {
  std::string name;
  std::vector<std::string> train;  // benchmark morphology names
  std::vector<std::string> test;   // held out for zero-shot evaluation
};

// All eight tasks, in the order of docs/benchmark.md, Tasks.
const std::vector<Task>& all_tasks();
// The task names, in all_tasks() order.
std::vector<std::string> task_names();
// The task called `name`; unknown names throw morph::Error listing the valid ones.
const Task& find_task(const std::string& name);

}  // namespace anymorph::morph
