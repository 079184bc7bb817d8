#include "commands.h"

namespace anymorph::tools {
void add_experiment_commands(CLI::App& /*app*/) {}
}  // namespace anymorph::tools
