// Runs the real `anymorph` binary (ANYMORPH_BIN) for the CLI tests of every suite.
#pragma once

#include <sys/wait.h>

#include <cstdio>
#include <stdexcept>
#include <string>

namespace anymorph::test {

struct Run {
  int code = -1;    // exit status (-1 if killed by a signal)
  std::string out;  // stdout and stderr together
};

// Each call reads its own pipe, so suites can run in parallel ctest processes.
inline Run run(const std::string& args) {
  const std::string cmd = std::string(ANYMORPH_BIN) + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) throw std::runtime_error("cannot start " + cmd);
  Run r;
  char buf[4096];
  while (fgets(buf, sizeof buf, p)) r.out += buf;
  const int st = pclose(p);
  r.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

}  // namespace anymorph::test
