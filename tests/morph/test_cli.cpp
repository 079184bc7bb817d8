// Smoke runs of the real `anymorph morph ...` binary.
#include <catch2/catch.hpp>

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <string>

#include "cli_run.h"

using anymorph::test::run;
using anymorph::test::Run;

namespace {

int count_lines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

}  // namespace

TEST_CASE("cli: morph list prints the 32 morphologies", "[cli]") {
  const Run r = run("morph list");
  INFO(r.out);
  REQUIRE(r.code == 0);
  CHECK(count_lines(r.out) == 33);  // header + 32 rows
  CHECK(r.out.find("hopper_3 ") != std::string::npos);
  CHECK(r.out.find("humanoid_2d_9_full") != std::string::npos);
  const Run t = run("morph list --task walkers");
  REQUIRE(t.code == 0);
  CHECK(count_lines(t.out) == 7);
  CHECK(t.out.find("walker_6_main") != std::string::npos);
}

TEST_CASE("cli: bad input exits non-zero with a clear message", "[cli]") {
  Run r = run("morph show walker_9_main");
  CHECK(r.code != 0);
  CHECK(r.out.find("anymorph: error: unknown morphology 'walker_9_main'") != std::string::npos);
  r = run("morph list --task ants");
  CHECK(r.code != 0);
  CHECK(r.out.find("unknown task 'ants'") != std::string::npos);
  const auto dir = std::filesystem::temp_directory_path() / "anymorph_cli_bad";
  r = run("morph generate --template hopper_5 --prune knee --name x --out " + dir.string());
  CHECK(r.code != 0);
  CHECK(r.out.find("no body named 'knee'") != std::string::npos);
}

TEST_CASE("cli: generate then show the produced file", "[cli]") {
  const auto dir = std::filesystem::temp_directory_path() / "anymorph_cli_generate";
  std::filesystem::remove_all(dir);
  Run r =
      run("morph generate --template hopper_5 --splice leg --prune foot --name my_hopper "
          "--out " +
          dir.string());
  INFO(r.out);
  REQUIRE(r.code == 0);
  const auto file = dir / "my_hopper.xml";
  REQUIRE(std::filesystem::exists(file));
  r = run("morph show " + file.string());
  REQUIRE(r.code == 0);
  CHECK(r.out.find("my_hopper  (family hopper, 3 bodies, 2 motors") != std::string::npos);
  r = run("morph show --json " + file.string());
  REQUIRE(r.code == 0);
  CHECK(r.out.find("\"action_tokens\": [20, 22]") != std::string::npos);
  r = run("morph random --family walker --count 5 --seed 3 --out " + dir.string());
  REQUIRE(r.code == 0);
  CHECK(std::filesystem::exists(dir / "walker_rand3_4.xml"));
  // Length variants of a benchmark body and of an MJCF file, readable back with their structure.
  r = run("morph lengths --from walker_2_main," + file.string() + " --count 2 --seed 5 --out " +
          dir.string());
  INFO(r.out);
  REQUIRE(r.code == 0);
  CHECK(r.out.find("wrote 4 length variants") != std::string::npos);
  r = run("morph show " + (dir / "my_hopper_len5_1.xml").string());
  REQUIRE(r.code == 0);
  CHECK(r.out.find("my_hopper_len5_1  (family hopper, 3 bodies, 2 motors") != std::string::npos);
  CHECK(std::filesystem::exists(dir / "walker_2_main_len5_0.xml"));
  // A variant's episode ends by its base body's limits scaled to its stand height, and show
  // says so; the base survives the file.
  r = run("morph show " + (dir / "walker_2_main_len5_0.xml").string());
  REQUIRE(r.code == 0);
  CHECK(r.out.find("length variant of: walker_2_main") != std::string::npos);
  CHECK(r.out.find("(limits: derived from walker_2_main (its base) by stand height ratio)") !=
        std::string::npos);
  CHECK(r.out.find("(0.54, 1.74)") == std::string::npos);
  // generate: scaling keeps the base, cutting a limb off drops it.
  r = run("morph generate --template walker_4_main --scale left1=1.1 --name w4s --out " +
          dir.string());
  REQUIRE(r.code == 0);
  r = run("morph generate --template " + (dir / "w4s.xml").string() +
          " --prune left2 --name w4s_cut --out " + dir.string());
  REQUIRE(r.code == 0);
  CHECK(run("morph show " + (dir / "w4s.xml").string())
            .out.find("length variant of: walker_4_main") != std::string::npos);
  r = run("morph show " + (dir / "w4s_cut.xml").string());
  CHECK(r.out.find("length variant of") == std::string::npos);
  CHECK(r.out.find("(limits: derived from walker_7_main by stand height ratio)") !=
        std::string::npos);
  r = run("morph lengths --from no_such_body --out " + dir.string());
  CHECK(r.code != 0);
  CHECK(r.out.find("unknown morphology 'no_such_body'") != std::string::npos);
  r = run("morph export --task hoppers --out " + dir.string());
  REQUIRE(r.code == 0);
  CHECK(std::filesystem::exists(dir / "hopper_4.xml"));
  std::filesystem::remove_all(dir);
}

TEST_CASE("cli: morph show gives the episode's reward and termination rule", "[cli]") {
  Run r = run("morph show walker_4_main");
  INFO(r.out);
  REQUIRE(r.code == 0);
  CHECK(r.out.find("reward = forward speed + 1 per step - 0.001 |a|^2, dt 0.008 s, at most 1000 "
                   "steps") != std::string::npos);
  CHECK(r.out.find("terminates when: root z leaves (0.664, 1.864) or |root angle| >= 1  (limits: "
                   "benchmark table)") != std::string::npos);
  r = run("morph show hopper_3");
  REQUIRE(r.code == 0);
  CHECK(r.out.find("root z leaves (0.45, inf) or |root angle| >= 1 or a state entry >= 100") !=
        std::string::npos);
  r = run("morph show --json cheetah_7_full");
  REQUIRE(r.code == 0);
  CHECK(r.out.find("\"alive_bonus\": 0, \"ctrl_cost\": 0.10000000000000001, \"z_lo\": null, "
                   "\"z_hi\": null, \"max_abs_angle\": null, \"bounded_state\": false, "
                   "\"limits_source\": \"cheetah: never terminates\"}") != std::string::npos);
}
