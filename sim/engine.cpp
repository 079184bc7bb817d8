#include "sim/engine.h"

#include "sim/world.h"
#ifdef ANYMORPH_HAVE_MUJOCO
#include "sim/mujoco_world.h"
#endif

namespace anymorph::sim {

std::unique_ptr<Engine> make_engine(const Model& model, const morph::Morphology& m,
                                    Physics physics) {
  require_physics(physics);
#ifdef ANYMORPH_HAVE_MUJOCO
  if (physics == Physics::mujoco) return std::make_unique<MujocoWorld>(model, m);
#else
  (void)m;
#endif
  return std::make_unique<World>(model);
}

}  // namespace anymorph::sim
