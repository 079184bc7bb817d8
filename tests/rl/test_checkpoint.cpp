#include <catch2/catch.hpp>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "rl/checkpoint.h"

using anymorph::rl::Checkpoint;
namespace fs = std::filesystem;

static fs::path tmp_file(const char* name) {
  return fs::temp_directory_path() / (std::string("anymorph_test_") + name);
}

TEST_CASE("checkpoint round-trips sections and leaves no temporary file") {
  Checkpoint ck;
  ck.put("weights", std::string("\0\1\2binary", 9));
  ck.put("counters", "step=42");
  const auto p = tmp_file("ck_ok.bin");
  ck.save(p.string());
  auto back = Checkpoint::load(p.string());
  CHECK(back.get("weights") == std::string("\0\1\2binary", 9));
  CHECK(back.get("counters") == "step=42");
  CHECK_THROWS_WITH(back.get("optimizer"), Catch::Contains("missing section 'optimizer'"));
  for (auto& e : fs::directory_iterator(p.parent_path()))
    CHECK(e.path().filename().string().find("ck_ok.bin.tmp") == std::string::npos);
  fs::remove(p);
}

TEST_CASE("corrupt, truncated or foreign checkpoints give clear errors") {
  Checkpoint ck;
  ck.put("a", std::string(1000, 'x'));
  const auto p = tmp_file("ck_bad.bin");
  ck.save(p.string());
  std::string bytes;
  {
    std::ifstream f(p, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(f), {});
  }
  auto write = [&](const std::string& b) {
    std::ofstream f(p, std::ios::binary | std::ios::trunc);
    f.write(b.data(), std::streamsize(b.size()));
  };
  std::string flipped = bytes;
  flipped[500] ^= 0x40;
  write(flipped);
  CHECK_THROWS_WITH(Checkpoint::load(p.string()), Catch::Contains("checksum mismatch"));
  write(bytes.substr(0, bytes.size() / 2));
  CHECK_THROWS_WITH(Checkpoint::load(p.string()), Catch::Contains(p.string()));
  write("hello, not a checkpoint at all");
  CHECK_THROWS_WITH(Checkpoint::load(p.string()), Catch::Contains("bad magic"));
  CHECK_THROWS_WITH(Checkpoint::load((p.string() + ".missing")), Catch::Contains("cannot open"));
  fs::remove(p);
}
