// anymorph: the command-line front end. Subcommands are registered by each area (commands.h);
// every error reaches the user as one line on stderr and a non-zero exit code.
#include <cstdio>
#include <exception>
#include <string>

#include "commands.h"
#include "core/build_info.h"

int main(int argc, char** argv) {
  CLI::App app{
      "anymorph: agent-agnostic reinforcement learning (AnyMorph) on Bullet, and on MuJoCo where "
      "the build has it"};
  app.require_subcommand(1);
  app.set_version_flag("--version",
                       std::string("anymorph 0.1.0, commit ") + anymorph::core::source_commit());
  CLI::App* bench = app.add_subcommand("bench", "Benchmarks: simulation and policy speed");
  bench->require_subcommand(1);
  anymorph::tools::add_morph_commands(app);
  anymorph::tools::add_sim_commands(app, *bench);
  anymorph::tools::add_policy_commands(app, *bench);
  anymorph::tools::add_rl_commands(app);
  anymorph::tools::add_experiment_commands(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "anymorph: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
