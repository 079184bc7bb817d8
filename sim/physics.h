// Which physics engine steps an environment. Bullet is the default; MuJoCo 2.2 (Debian's
// libmujoco-dev) is the reference physics of the published benchmark numbers and is compiled in
// only when the build found it (CMake option ANYMORPH_MUJOCO).
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace anymorph::sim {

enum class Physics { bullet, mujoco };

// "bullet" or "mujoco"; throws std::invalid_argument naming the choices otherwise.
Physics parse_physics(std::string_view name);
const char* physics_name(Physics p);
// Backends this build can run.
bool physics_available(Physics p);
std::vector<std::string> available_physics();
// Throws std::runtime_error naming the package and the CMake option when `p` is not compiled in.
void require_physics(Physics p);

}  // namespace anymorph::sim
