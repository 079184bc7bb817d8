// Smoke runs of the real binary: `anymorph sim run` and `anymorph bench sim`.
#include <sys/wait.h>
#include <array>
#include <catch2/catch.hpp>
#include <cstdio>
#include <memory>
#include <string>

#include "cli_run.h"

using anymorph::test::run;
using anymorph::test::Run;

TEST_CASE("anymorph sim run prints returns, lengths and termination reasons") {
  const Run r = run("sim run --morph hopper_3 --steps 300 --policy random --seed 4");
  INFO(r.out);
  CHECK(r.code == 0);
  CHECK(r.out.find("episode") != std::string::npos);
  CHECK(r.out.find("return") != std::string::npos);
  CHECK(r.out.find("length") != std::string::npos);
  CHECK(r.out.find("root") != std::string::npos);  // hoppers fall: a termination reason
  // Same seed, same output.
  CHECK(run("sim run --morph hopper_3 --steps 300 --policy random --seed 4").out == r.out);
}

TEST_CASE("anymorph sim run rejects bad input with a clear error") {
  Run r = run("sim run --morph no_such_robot --steps 10");
  CHECK(r.code == 1);
  CHECK(r.out.find("anymorph: error:") != std::string::npos);
  CHECK(r.out.find("no_such_robot") != std::string::npos);
  r = run("sim run --morph cheetah_7_full --steps 10 --policy clever");
  CHECK(r.code != 0);
}

TEST_CASE("anymorph bench sim --json prints one object per morphology") {
  const Run r = run("bench sim --morph walker_2_main --steps 200 --json");
  INFO(r.out);
  REQUIRE(r.code == 0);
  CHECK(r.out.find("\"morph\":\"walker_2_main\"") != std::string::npos);
  CHECK(r.out.find("\"env_steps_per_s\":") != std::string::npos);
}
