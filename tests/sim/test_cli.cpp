// Smoke runs of the real binary: `anymorph sim run` and `anymorph bench sim`.
#include <sys/wait.h>
#include <array>
#include <catch2/catch.hpp>
#include <cstdio>
#include <memory>
#include <string>

namespace {

struct Run {
  int status;
  std::string out;
};

Run run(const std::string& args) {
  const std::string cmd = std::string(ANYMORPH_BIN) + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  REQUIRE(p != nullptr);
  std::string out;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
  const int st = pclose(p);
  return {WIFEXITED(st) ? WEXITSTATUS(st) : -1, out};
}

}  // namespace

TEST_CASE("anymorph sim run prints returns, lengths and termination reasons") {
  const Run r = run("sim run --morph hopper_3 --steps 300 --policy random --seed 4");
  INFO(r.out);
  CHECK(r.status == 0);
  CHECK(r.out.find("episode") != std::string::npos);
  CHECK(r.out.find("return") != std::string::npos);
  CHECK(r.out.find("length") != std::string::npos);
  CHECK(r.out.find("root") != std::string::npos);  // hoppers fall: a termination reason
  // Same seed, same output.
  CHECK(run("sim run --morph hopper_3 --steps 300 --policy random --seed 4").out == r.out);
}

TEST_CASE("anymorph sim run rejects bad input with a clear error") {
  Run r = run("sim run --morph no_such_robot --steps 10");
  CHECK(r.status == 1);
  CHECK(r.out.find("anymorph: error:") != std::string::npos);
  CHECK(r.out.find("no_such_robot") != std::string::npos);
  r = run("sim run --morph cheetah_7_full --steps 10 --policy clever");
  CHECK(r.status != 0);
}

TEST_CASE("anymorph bench sim --json prints one object per morphology") {
  const Run r = run("bench sim --morph walker_2_main --steps 200 --json");
  INFO(r.out);
  REQUIRE(r.status == 0);
  CHECK(r.out.find("\"morph\":\"walker_2_main\"") != std::string::npos);
  CHECK(r.out.find("\"env_steps_per_s\":") != std::string::npos);
}
