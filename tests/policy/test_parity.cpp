// Parity with PyTorch 1.13 (fixtures in ANYMORPH_SHARED_DIR, written by the PyTorch anchor of
// docs/performance.md): outputs, the last cross-attention, input gradients and every parameter
// gradient of the actor and the critic.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>

#include "tools/bench_policy.h"
#include "tools/policy_check.h"

using namespace anymorph::policy;

namespace {
// Every entry below tol; at `medium`, the input and parameter gradients (grad_*) below grad_tol.
template <class T>
void parity(const std::string& kind, double tol, MatmulPrecision mm = MatmulPrecision::highest,
            double grad_tol = 0) {
  const std::string dir = std::string(ANYMORPH_SHARED_DIR) + "/fixtures/torch_parity/";
  const std::string w = dir + kind + "_weights.safetensors", io = dir + kind + "_io.safetensors",
                    g = dir + kind + "_grads.safetensors";
  const SafeTensors gs = read_safetensors(g);
  const ParityReport r =
      run_parity<T>(read_safetensors(w), w, read_safetensors(io), io, &gs, g, mm);
  CHECK(kind_name(r.kind) == kind);
  // every output, input gradient, attention map and all parameter gradients were compared
  const std::size_t expected =
      2 + 1 + (kind == "critic" ? 1 : 0) + Model<T>(r.config, r.kind).tensors().specs().size();
  CHECK(r.entries.size() == expected);
  for (const auto& e : r.entries) {
    const char* type = sizeof(T) == 8 ? "double" : mm == MatmulPrecision::medium ? "bf16" : "float";
    const double bound = grad_tol > 0 && e.name.rfind("grad", 0) == 0 ? grad_tol : tol;
    std::printf("parity %-6s %-6s %-62s max rel err %.3e\n", kind.c_str(), type, e.name.c_str(),
                e.rel_error);
    INFO(kind << " " << e.name << ": max relative error " << e.rel_error << " (tol " << bound
              << ")");
    CHECK(e.rel_error < bound);
  }
}
}  // namespace

TEST_CASE("actor matches PyTorch in double", "[parity]") {
  parity<double>("actor", 1e-9);
}
TEST_CASE("critic matches PyTorch in double", "[parity]") {
  parity<double>("critic", 1e-9);
}
TEST_CASE("actor matches PyTorch in float", "[parity]") {
  parity<float>("actor", 1e-3);
}
TEST_CASE("critic matches PyTorch in float", "[parity]") {
  parity<float>("critic", 1e-3);
}

// Mixed precision (bfloat16 operands, float accumulation and everything else float) is not the
// computation PyTorch ran, so it gets its own bounds: bf16 keeps 8 significant bits (relative
// rounding 2^-9 = 2e-3 per operand), which the outputs show about as is (3.4e-3 measured) and the
// gradients, through up to 12 products in a row, about ten times (up to 4.3e-2 measured). A
// wrongly packed operand or a lost k-pair gives errors of order one.
TEST_CASE("actor matches PyTorch at medium matmul precision within bfloat16's error", "[parity]") {
  parity<float>("actor", 1e-2, MatmulPrecision::medium, 1e-1);
}
TEST_CASE("critic matches PyTorch at medium matmul precision within bfloat16's error", "[parity]") {
  parity<float>("critic", 1e-2, MatmulPrecision::medium, 1e-1);
}

TEST_CASE("parity detects a wrong weight", "[parity]") {
  const std::string dir = std::string(ANYMORPH_SHARED_DIR) + "/fixtures/torch_parity/";
  SafeTensors w = read_safetensors(dir + "actor_weights.safetensors");
  for (auto& t : w.tensors)
    if (t.name == "transformer.encoder.layers.1.linear2.bias") {
      double v;
      std::memcpy(&v, t.bytes.data(), 8);
      v += 1e-3;
      std::memcpy(t.bytes.data(), &v, 8);
    }
  const ParityReport r =
      run_parity<double>(w, "w", read_safetensors(dir + "actor_io.safetensors"), "io", nullptr, "");
  CHECK(r.entries.front().name == "output");
  CHECK(r.entries.front().rel_error > 1e-6);
}

namespace {
// The bench on a tiny model, one repetition each.
PolicyBenchOptions tiny_bench_options(int threads) {
  PolicyBenchOptions o;
  o.config = ModelConfig{40, 8, 4, 8, 8, 2, 12, 1};
  o.n_obs = 10;
  o.n_act = 3;
  o.batch = 4;
  o.reps = 1;
  o.threads = threads;
  return o;
}
}  // namespace

TEST_CASE("the benchmark's TD3 unit runs end to end on a tiny model", "[bench]") {
  const PolicyBenchOptions o = tiny_bench_options(1);
  const PolicyBenchResult r = run_policy_bench(o);
  CHECK(r.td3_unit_ms > 0);
  CHECK(r.actor_fwd_b1_ms > 0);
  CHECK(r.td3_unit_flops > r.actor_fwdbwd_flops);
}

TEST_CASE("the benchmark measures what one sync of the batch-1 team costs", "[bench]") {
  CHECK(team_sync_us(1) == 0);
  // Two threads, even where they must share one cpu (the barrier yields then): a wait takes a
  // cache-line handoff at least. How long it takes is the benchmark's to say, not a test's (a
  // loaded machine makes it a scheduler quantum).
  const double us = team_sync_us(2, 200);
  CHECK(us > 0.005);
  CHECK(std::isfinite(us));
  PolicyBenchOptions o = tiny_bench_options(2);
  o.td3 = o.fwd = o.fwdbwd = false;
  CHECK(run_policy_bench(o).team_sync_us > 0);
  o.threads = 1;
  CHECK(run_policy_bench(o).team_sync_us == 0);
}
