#include "commands.h"

namespace anymorph::tools {
void add_sim_commands(CLI::App& /*app*/, CLI::App& /*bench*/) {}
}  // namespace anymorph::tools
