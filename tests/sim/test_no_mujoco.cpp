// A build without MuJoCo: asking for it is a clear error that names the package to install.
#include <catch2/catch.hpp>
#include <string>

#include "cli_run.h"
#include "morphologies/library.h"
#include "sim/env.h"

using namespace anymorph;

TEST_CASE("without MuJoCo, --physics mujoco names the package and the CMake option") {
  CHECK_FALSE(sim::physics_available(sim::Physics::mujoco));
  try {
    sim::Env env(morph::make_benchmark("walker_7_main"), {sim::Physics::mujoco});
    FAIL("made a MuJoCo environment in a build without MuJoCo");
  } catch (const std::runtime_error& e) {
    CHECK_THAT(std::string(e.what()),
               Catch::Contains("libmujoco-dev") && Catch::Contains("ANYMORPH_MUJOCO"));
  }
  const auto r = anymorph::test::run("sim run --physics mujoco --morph walker_7_main --steps 3");
  CHECK(r.code != 0);
  CHECK_THAT(r.out, Catch::Contains("libmujoco-dev"));
}
