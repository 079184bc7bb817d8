#include "commands.h"

namespace anymorph::tools {
void add_morph_commands(CLI::App& /*app*/) {}
}  // namespace anymorph::tools
