// Each folder contributes its subcommands to the one `anymorph` CLI through these functions.
#pragma once
#include <CLI/CLI.hpp>
#include <string>

namespace anymorph::tools {

// `bench` is the shared `anymorph bench` subcommand; each area adds `bench <area>` under it.
void add_morph_commands(CLI::App& app);
void add_sim_commands(CLI::App& app, CLI::App& bench);
void add_policy_commands(CLI::App& app, CLI::App& bench);
void add_rl_commands(CLI::App& app);
void add_experiment_commands(CLI::App& app);  // robustness, attention, plot, render, experiment

// The command-line flag of a config field: "max_episode_steps" -> "--max-episode-steps".
inline std::string flag_name(const char* field) {
  std::string s = field;
  for (char& c : s)
    if (c == '_') c = '-';
  return "--" + s;
}

// The flag of a list-valued config field (morphs, validation): one value per comma-separated
// item, so that "--morphs a,b" is two bodies; train and experiment both declare theirs here.
inline CLI::Option* add_list_flag(CLI::App& cmd, const char* field, const std::string& help) {
  return cmd.add_option(flag_name(field))
      ->description(help)
      ->delimiter(',')
      ->type_size(1)
      ->expected(1, 1000);
}

// `--physics bullet|mujoco` into `target` (sim::parse_physics reads it); `what` ends the help.
CLI::Option* add_physics_option(CLI::App* cmd, std::string& target, const std::string& what);

}  // namespace anymorph::tools
