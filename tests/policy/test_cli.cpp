// `anymorph policy check`, `anymorph bench policy` and `anymorph bench gemm` through the real
// binary.
#include <sys/wait.h>

#include <catch2/catch.hpp>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "policy/io/safetensors.h"
#include "policy/kernels/gemm.h"

#include "cli_run.h"

using anymorph::test::run;
using anymorph::test::Run;

using namespace anymorph::policy;

namespace {
const std::string kDir = std::string(ANYMORPH_SHARED_DIR) + "/fixtures/torch_parity/";
std::string fixture_args(const std::string& kind, bool grads = true) {
  return "--weights " + kDir + kind + "_weights.safetensors --io " + kDir + kind +
         "_io.safetensors" + (grads ? " --grads " + kDir + kind + "_grads.safetensors" : "");
}
}  // namespace

TEST_CASE("policy check passes on the PyTorch fixtures", "[cli]") {
  for (const char* kind : {"actor", "critic"}) {
    const Run r = run("policy check " + fixture_args(kind));
    INFO(r.out);
    CHECK(r.code == 0);
    CHECK_THAT(r.out, Catch::Contains(std::string(kind) + " V_obs=64"));
    CHECK_THAT(r.out,
               Catch::Contains("grad:transformer.decoder.layers.1.multihead_attn.in_proj_weight"));
    CHECK_THAT(r.out, Catch::Contains(" 0 of "));
  }
  const Run f = run("policy check --precision float --tol 1e-3 " + fixture_args("critic"));
  INFO(f.out);
  CHECK(f.code == 0);
}

TEST_CASE("policy check fails on a tolerance of zero and on perturbed references", "[cli]") {
  const Run zero = run("policy check --tol 0 " + fixture_args("actor", false));
  CHECK(zero.code == 1);
  CHECK_THAT(zero.out,
             Catch::Contains("FAIL") && Catch::Contains("anymorph: error: policy check failed"));

  // a reference output off by 1e-6 relative must be caught at the default tolerance
  SafeTensors io = read_safetensors(kDir + "critic_io.safetensors");
  for (auto& t : io.tensors)
    if (t.name == "output") {
      double v;
      std::memcpy(&v, t.bytes.data() + 8, 8);
      v *= 1 + 1e-6;
      std::memcpy(t.bytes.data() + 8, &v, 8);
    }
  const std::string p =
      (std::filesystem::temp_directory_path() / "anymorph_policy_perturbed_io.safetensors")
          .string();
  write_safetensors(p, io);
  const Run pert = run("policy check --weights " + kDir + "critic_weights.safetensors --io " + p);
  INFO(pert.out);
  CHECK(pert.code == 1);
  CHECK_THAT(pert.out, Catch::Contains("output") && Catch::Contains("FAIL"));

  // a corrupt weights file is an error naming the file, not a crash
  std::filesystem::copy_file(kDir + "actor_weights.safetensors", p,
                             std::filesystem::copy_options::overwrite_existing);
  std::filesystem::resize_file(p, 5000);
  const Run bad = run("policy check --weights " + p + " --io " + kDir + "actor_io.safetensors");
  CHECK(bad.code == 1);
  CHECK_THAT(bad.out, Catch::Contains("anymorph: error: " + p));
  std::filesystem::remove(p);
}

TEST_CASE("bench policy prints one JSON line with the timings", "[cli]") {
  const Run r = run("bench policy --size small --reps 1 --threads 1 --json --no-td3");
  INFO(r.out);
  CHECK(r.code == 0);
  for (const char* key :
       {"actor_fwd_b100_ms", "actor_fwdbwd_b100_ms", "actor_fwd_b1_ms", "\"threads\": 1"})
    CHECK_THAT(r.out, Catch::Contains(key));
  CHECK(std::count(r.out.begin(), r.out.end(), '\n') == 1);
}

TEST_CASE("bench policy --only runs the named measurements and reports the others as null",
          "[cli]") {
  const Run r = run("bench policy --size small --reps 1 --threads 1 --json --only b1");
  INFO(r.out);
  CHECK(r.code == 0);
  CHECK_THAT(r.out, Catch::Contains("\"actor_fwd_b100_ms\": null"));
  CHECK_THAT(r.out, Catch::Contains("\"td3_unit_ms\": null"));
  CHECK_THAT(r.out, !Catch::Contains("\"actor_fwd_b1_ms\": null"));
  CHECK_THAT(r.out, Catch::Contains("\"team_sync_us\": null"));  // one thread: no team
  const Run two = run("bench policy --size small --reps 1 --threads 2 --json --only b1");
  INFO(two.out);
  CHECK(two.code == 0);
  CHECK_THAT(two.out, Catch::Contains("\"team_sync_us\": "));
  CHECK_THAT(two.out, !Catch::Contains("\"team_sync_us\": null"));
  const Run base =
      run("bench policy --model smp --size small --reps 1 --threads 2 --json --only b1");
  INFO(base.out);
  CHECK(base.code == 0);
  CHECK_THAT(base.out, Catch::Contains("\"team_sync_us\": null"));  // no batch-1 team
  const Run bad = run("bench policy --only b2");
  CHECK(bad.code != 0);
  CHECK_THAT(bad.out, Catch::Contains("b2"));
}

TEST_CASE("policy check at medium matmul precision: bf16 errors pass a bf16 tolerance only",
          "[cli]") {
  const Run ok = run("policy check --precision float --matmul-precision medium --tol 0.1 " +
                     fixture_args("actor"));
  INFO(ok.out);
  CHECK(ok.code == 0);
  if (bf16_matmul_available()) {
    CHECK_THAT(ok.out, Catch::Contains("float, bfloat16 products"));
    // the float tolerance is too tight for bfloat16 operands (gradients are off by ~1e-2)
    const Run tight = run("policy check --precision float --matmul-precision medium --tol 1e-3 " +
                          fixture_args("actor"));
    CHECK(tight.code == 1);
  }
  const Run dbl = run("policy check --matmul-precision medium " + fixture_args("actor"));
  CHECK(dbl.code != 0);
  CHECK_THAT(dbl.out, Catch::Contains("--precision float only"));
}

TEST_CASE("bench policy and bench gemm report the matmul precision they ran", "[cli]") {
  const Run r = run(
      "bench policy --size small --reps 1 --threads 1 --json --only b1 --matmul-precision medium");
  INFO(r.out);
  CHECK(r.code == 0);
  CHECK_THAT(r.out, Catch::Contains("\"matmul_precision\": \"medium\""));
  CHECK_THAT(r.out,
             Catch::Contains(bf16_matmul_available() ? "\"bf16\": true" : "\"bf16\": false"));
  const Run bad = run("bench policy --matmul-precision fast");
  CHECK(bad.code != 0);
  CHECK_THAT(bad.out, Catch::Contains("fast"));

  const Run g = run("bench gemm --reps 1");
  INFO(g.out);
  CHECK(g.code == 0);
  // one row per product shape, each with two timings and two rates
  int rows = 0;
  std::istringstream lines(g.out);
  for (std::string line; std::getline(lines, line);) {
    std::istringstream ws(line);
    std::vector<std::string> f;
    for (std::string w; ws >> w;) f.push_back(w);
    if (f.size() < 8 || f[0] == "product" || f[0] == "gemm") continue;
    const std::size_t n = f.size();
    // Times must be positive; rates are printed to 0.1 GFLOP/s, which a starved sanitizer
    // build can round to 0.0.
    for (std::size_t i : {n - 4, n - 2}) CHECK(std::atof(f[i].c_str()) > 0);
    for (std::size_t i : {n - 3, n - 1}) CHECK(std::atof(f[i].c_str()) >= 0);
    ++rows;
  }
  CHECK(rows == 8);
}

TEST_CASE("bench policy and bench gemm reject counts out of range with the range", "[cli]") {
  for (const char* args : {"bench policy --reps 0", "bench policy --threads -1",
                           "bench gemm --threads 0", "bench gemm --reps -3"}) {
    const Run r = run(args);
    INFO(args << "\n" << r.out);
    CHECK(r.code != 0);
    CHECK_THAT(r.out, Catch::Contains("not in range"));
    // the bounds are the option's own, not a double's largest value spelled out
    CHECK_THAT(r.out, !Catch::Contains("179769313486231570"));
  }
  const Run r = run("bench policy --reps 0");
  CHECK_THAT(r.out, Catch::Contains("--reps: Value 0 not in range 1 to 1000000"));
}
