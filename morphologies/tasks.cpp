#include "morphologies/tasks.h"

namespace anymorph::morph {
namespace {

std::vector<std::string> join(std::initializer_list<const std::vector<std::string>*> parts) {
  std::vector<std::string> out;
  for (const auto* p : parts) out.insert(out.end(), p->begin(), p->end());
  return out;
}

std::vector<Task> build_tasks() {
  const std::vector<std::string> cheetah_test{"cheetah_3_balanced", "cheetah_5_back",
                                              "cheetah_6_front"};
  const std::vector<std::string> cheetah_train{
      "cheetah_2_back",     "cheetah_2_front",    "cheetah_3_back", "cheetah_3_front",
      "cheetah_4_allback",  "cheetah_4_allfront", "cheetah_4_back", "cheetah_4_front",
      "cheetah_5_balanced", "cheetah_5_front",    "cheetah_6_back", "cheetah_7_full"};
  const std::vector<std::string> walker_train{"walker_2_main", "walker_4_main", "walker_5_main",
                                              "walker_7_main"};
  const std::vector<std::string> walker_test{"walker_3_main", "walker_6_main"};
  const std::vector<std::string> humanoid_train{
      "humanoid_2d_7_left_arm",  "humanoid_2d_7_lower_arms", "humanoid_2d_7_right_arm",
      "humanoid_2d_7_right_leg", "humanoid_2d_8_left_knee",  "humanoid_2d_9_full"};
  const std::vector<std::string> humanoid_test{"humanoid_2d_7_left_leg",
                                               "humanoid_2d_8_right_knee"};
  const std::vector<std::string> hopper_train{"hopper_3", "hopper_4", "hopper_5"};
  const std::vector<std::string> none;
  return {
      {"cheetahs", cheetah_train, cheetah_test},
      {"walkers", walker_train, walker_test},
      {"humanoids", humanoid_train, humanoid_test},
      {"hoppers", hopper_train, none},
      {"walker_humanoids", join({&walker_train, &humanoid_train}),
       join({&walker_test, &humanoid_test})},
      {"walker_humanoid_hoppers", join({&walker_train, &humanoid_train, &hopper_train}),
       join({&walker_test, &humanoid_test})},
      {"cheetah_walker_humanoids", join({&cheetah_train, &walker_train, &humanoid_train}),
       join({&cheetah_test, &walker_test, &humanoid_test})},
      {"cheetah_walker_humanoid_hoppers",
       join({&cheetah_train, &walker_train, &humanoid_train, &hopper_train}),
       join({&cheetah_test, &walker_test, &humanoid_test})},
  };
}

}  // namespace

const std::vector<Task>& all_tasks() {
  static const std::vector<Task> tasks = build_tasks();
  return tasks;
}

std::vector<std::string> task_names() {
  std::vector<std::string> out;
  for (const Task& t : all_tasks()) out.push_back(t.name);
  return out;
}

const Task& find_task(const std::string& name) {
  for (const Task& t : all_tasks())
    if (t.name == name) return t;
  std::string list;
  for (const Task& t : all_tasks()) list += (list.empty() ? "" : ", ") + t.name;
  throw Error("unknown task '" + name + "' (tasks: " + list + ")");
}

}  // namespace anymorph::morph
