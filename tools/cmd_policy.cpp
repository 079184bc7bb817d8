#include "commands.h"

namespace anymorph::tools {
void add_policy_commands(CLI::App& /*app*/, CLI::App& /*bench*/) {}
}  // namespace anymorph::tools
