#include "commands.h"

namespace anymorph::tools {
void add_rl_commands(CLI::App& /*app*/) {}
}  // namespace anymorph::tools
