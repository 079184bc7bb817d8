#include "sim/physics.h"

#include <stdexcept>

namespace anymorph::sim {

Physics parse_physics(std::string_view name) {
  if (name == "bullet") return Physics::bullet;
  if (name == "mujoco") return Physics::mujoco;
  throw std::invalid_argument("unknown physics '" + std::string(name) +
                              "' (choose bullet or mujoco)");
}

const char* physics_name(Physics p) {
  return p == Physics::mujoco ? "mujoco" : "bullet";
}

bool physics_available(Physics p) {
#ifdef ANYMORPH_HAVE_MUJOCO
  (void)p;
  return true;
#else
  return p == Physics::bullet;
#endif
}

std::vector<std::string> available_physics() {
  std::vector<std::string> out{"bullet"};
  if (physics_available(Physics::mujoco)) out.emplace_back("mujoco");
  return out;
}

void require_physics(Physics p) {
  if (!physics_available(p))
    throw std::runtime_error(
        "this build has no MuJoCo backend: install Debian's libmujoco-dev and rebuild with "
        "-DANYMORPH_MUJOCO=ON (scripts/setup.sh does both)");
}

}  // namespace anymorph::sim
