// `anymorph policy check`: parity of a model with reference outputs (PyTorch fixtures);
// `anymorph bench policy`: actor and TD3-update timings.
#include <algorithm>
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <omp.h>

#include "commands.h"
#include "tools/bench_policy.h"
#include "tools/policy_check.h"

namespace anymorph::tools {

namespace {

struct CheckArgs {
  std::string weights, io, grads, precision = "double", matmul = "highest";
  double tol = 1e-9;
};

void run_check(const CheckArgs& a) {
  using namespace anymorph::policy;
  const SafeTensors w = read_safetensors(a.weights), io = read_safetensors(a.io);
  std::unique_ptr<SafeTensors> g;
  if (!a.grads.empty()) g = std::make_unique<SafeTensors>(read_safetensors(a.grads));
  const MatmulPrecision mm = parse_matmul_precision(a.matmul);
  if (mm != MatmulPrecision::highest && a.precision != "float")
    throw std::invalid_argument("--matmul-precision " + a.matmul +
                                " applies to --precision float only");
  const ParityReport r = a.precision == "float"
                             ? run_parity<float>(w, a.weights, io, a.io, g.get(), a.grads, mm)
                             : run_parity<double>(w, a.weights, io, a.io, g.get(), a.grads);
  const ModelConfig& c = r.config;
  std::printf("%s: %s V_obs=%d V_act=%d D=%d M=%d d=%d heads=%d ff=%d layers=%d, %s\n",
              a.weights.c_str(), kind_name(r.kind), c.V_obs, c.V_act, c.D, c.M, c.d_model, c.heads,
              c.ff, c.layers,
              a.precision != "float"          ? a.precision.c_str()
              : bf16_products(mm)             ? "float, bfloat16 products"
              : mm == MatmulPrecision::medium ? "float (no AVX512-BF16 here: float products)"
                                              : "float");
  int bad = 0;
  for (const auto& e : r.entries) {
    const bool ok = e.rel_error < a.tol;
    bad += !ok;
    std::printf("  %-64s max rel err %.3e  %s\n", e.name.c_str(), e.rel_error, ok ? "ok" : "FAIL");
  }
  std::printf("worst %.3e, tolerance %.1e: %d of %zu above\n", r.worst(), a.tol, bad,
              r.entries.size());
  if (bad)
    throw std::runtime_error("policy check failed: " + std::to_string(bad) + " of " +
                             std::to_string(r.entries.size()) +
                             " compared tensors exceed the tolerance " + std::to_string(a.tol));
}

struct BenchArgs {
  int threads = 0, reps = 5;
  bool json = false, no_td3 = false;
  std::string size = "paper", model = "anymorph", matmul = "highest";
  std::vector<std::string> only;  // empty: all measurements
};

void run_bench(const BenchArgs& a) {
  using namespace anymorph::policy;
  PolicyBenchOptions o;
  const bool small = a.size == "small";
  o.model = a.model;
  o.config = small ? ModelConfig::small() : ModelConfig::paper();
  o.amorpheus = small ? AmorpheusConfig::small() : AmorpheusConfig::paper();
  o.smp = small ? SmpConfig::small() : SmpConfig::paper();
  o.threads = a.threads;
  o.reps = a.reps;
  o.matmul = parse_matmul_precision(a.matmul);
  auto wanted = [&](const char* m) {
    return a.only.empty() || std::find(a.only.begin(), a.only.end(), m) != a.only.end();
  };
  o.fwd = wanted("fwd");
  o.fwdbwd = wanted("fwdbwd");
  o.fwd_b1 = wanted("b1");
  o.td3 = !a.no_td3 && wanted("td3");
  const PolicyBenchResult r = run_policy_bench(o);
  auto gflops = [](double flops, double ms) { return ms > 0 ? flops / (ms * 1e6) : 0.0; };
  if (a.json) {
    // a measurement that was not run is null
    auto num = [](bool ran, double v) { return ran ? std::to_string(v) : std::string("null"); };
    std::printf(
        "{\"bench\": \"policy\", \"model\": \"%s\", \"size\": \"%s\", \"threads\": %d, "
        "\"matmul_precision\": \"%s\", \"bf16\": %s, \"n_obs\": "
        "%d, \"n_act\": %d, \"batch\": %d, \"actor_fwd_b100_ms\": %s, \"actor_fwdbwd_b100_ms\": "
        "%s, "
        "\"actor_fwd_b1_ms\": %s, \"td3_unit_ms\": %s, \"actor_fwd_b100_gflops\": %s, "
        "\"actor_fwdbwd_b100_gflops\": %s, \"actor_fwd_b1_gflops\": %s, \"td3_unit_gflops\": %s, "
        "\"team_sync_us\": %s}\n",
        a.model.c_str(), a.size.c_str(), r.threads, a.matmul.c_str(), r.bf16 ? "true" : "false",
        o.n_obs, o.n_act, o.batch, num(o.fwd, r.actor_fwd_b100_ms).c_str(),
        num(o.fwdbwd, r.actor_fwdbwd_b100_ms).c_str(), num(o.fwd_b1, r.actor_fwd_b1_ms).c_str(),
        num(o.td3, r.td3_unit_ms).c_str(),
        num(o.fwd, gflops(r.actor_fwd_flops, r.actor_fwd_b100_ms)).c_str(),
        num(o.fwdbwd, gflops(r.actor_fwdbwd_flops, r.actor_fwdbwd_b100_ms)).c_str(),
        num(o.fwd_b1, gflops(r.actor_fwd_b1_flops, r.actor_fwd_b1_ms)).c_str(),
        num(o.td3, gflops(r.td3_unit_flops, r.td3_unit_ms)).c_str(),
        num(r.team_sync_us > 0, r.team_sync_us).c_str());
    return;
  }
  std::printf("policy bench: %s, %s size, float%s, N_S=%d N_A=%d, threads=%d (medians)\n",
              a.model.c_str(), a.size.c_str(), r.bf16 ? " with bfloat16 products" : "", o.n_obs,
              o.n_act, r.threads);
  auto row = [&](const char* what, double ms, double flops) {
    std::printf("  %-48s %10.3f ms  %7.1f GFLOP/s\n", what, ms, gflops(flops, ms));
  };
  if (o.fwd) row("actor forward, batch 100", r.actor_fwd_b100_ms, r.actor_fwd_flops);
  if (o.fwdbwd)
    row("actor forward+backward, batch 100", r.actor_fwdbwd_b100_ms, r.actor_fwdbwd_flops);
  if (o.fwd_b1) row("actor forward, batch 1", r.actor_fwd_b1_ms, r.actor_fwd_b1_flops);
  if (r.team_sync_us > 0)
    std::printf("  %-48s %10.3f us  (batch 1 syncs its threads every layer)\n",
                "one sync of the batch-1 team", r.team_sync_us);
  if (o.td3)
    row("TD3 unit (2 critic + 1 actor update), batch 100", r.td3_unit_ms, r.td3_unit_flops);
}

void run_gemm_bench_cmd(int reps, int threads) {
  using namespace anymorph::policy;
  omp_set_num_threads(threads);
  std::printf("gemm bench: %d thread(s), medians; medium = bfloat16 operands%s\n", threads,
              bf16_matmul_available() ? "" : " (not available here: computed as highest)");
  std::printf("  %-36s %5s %5s %5s %5s %10s %8s %10s %8s\n", "product", "M", "N", "K", "calls",
              "highest ms", "GFLOP/s", "medium ms", "GFLOP/s");
  for (const GemmBenchRow& r : run_gemm_bench(reps))
    std::printf("  %-36s %5d %5d %5d %5d %10.3f %8.1f %10.3f %8.1f\n", r.name.c_str(), r.M, r.N,
                r.K, r.calls, r.highest_ms, r.flops / (r.highest_ms * 1e6), r.medium_ms,
                r.flops / (r.medium_ms * 1e6));
}

}  // namespace

void add_policy_commands(CLI::App& app, CLI::App& bench) {
  CLI::App* policy = app.add_subcommand("policy", "The neural-network policy: checks");
  policy->require_subcommand(1);
  auto check_args = std::make_shared<CheckArgs>();
  CLI::App* check = policy->add_subcommand("check",
                                           "Compare a model's outputs and gradients with reference "
                                           "values (PyTorch fixtures); exit 1 above the tolerance");
  check->add_option("--weights", check_args->weights, "model weights (.safetensors)")->required();
  check
      ->add_option("--io", check_args->io,
                   "inputs and reference outputs: obs_ids, act_ids, state, [action], output, "
                   "[cotangent, grad_state, grad_action, cross_attention_last]")
      ->required();
  check->add_option("--grads", check_args->grads, "reference parameter gradients (.safetensors)");
  check->add_option("--tol", check_args->tol, "largest accepted relative error (default 1e-9)");
  check->add_option("--precision", check_args->precision, "double (default) or float")
      ->check(CLI::IsMember({"double", "float"}));
  check
      ->add_option("--matmul-precision", check_args->matmul,
                   "float products: highest (default) or medium (bfloat16 operands, float "
                   "accumulation; expect ~1e-2 errors)")
      ->check(CLI::IsMember({"highest", "medium"}));
  check->callback([check_args] { run_check(*check_args); });

  auto bench_args = std::make_shared<BenchArgs>();
  CLI::App* b = bench.add_subcommand(
      "policy", "Time the actor (batch 100 and 1) and one TD3 unit at N_S=133, N_A=6, float");
  // Ranges, not CLI11's PositiveNumber: its message spells out DBL_MAX as the upper bound.
  b->add_option("--threads", bench_args->threads, "OpenMP threads (default, or 0: all cores)")
      ->check(CLI::Range(0, 1024));
  b->add_option("--reps", bench_args->reps, "timed repetitions (median reported)")
      ->check(CLI::Range(1, 1000000));
  b->add_flag("--json", bench_args->json, "print one JSON line");
  b->add_flag("--no-td3", bench_args->no_td3, "skip the TD3 unit");
  b->add_option("--only", bench_args->only,
                "run only these measurements (fwd, fwdbwd, b1, td3), e.g. to profile one")
      ->delimiter(',')
      ->check(CLI::IsMember({"fwd", "fwdbwd", "b1", "td3"}));
  b->add_option("--model", bench_args->model,
                "anymorph (default), amorpheus or smp (on cheetah_7_full's body tree)")
      ->check(CLI::IsMember({"anymorph", "amorpheus", "smp"}));
  b->add_option("--size", bench_args->size, "paper (default) or small")
      ->check(CLI::IsMember({"paper", "small"}));
  b->add_option("--matmul-precision", bench_args->matmul,
                "highest (default: float products) or medium (bfloat16 operands, float "
                "accumulation, as torch.set_float32_matmul_precision)")
      ->check(CLI::IsMember({"highest", "medium"}));
  b->callback([bench_args] { run_bench(*bench_args); });

  auto gemm_reps = std::make_shared<int>(9);
  auto gemm_threads = std::make_shared<int>(1);
  CLI::App* gb = bench.add_subcommand(
      "gemm", "Time the policy's product shapes at both matmul precisions (highest, medium)");
  gb->add_option("--reps", *gemm_reps, "timed repetitions per round (median of 3 rounds' medians)")
      ->check(CLI::Range(1, 1000000));
  gb->add_option("--threads", *gemm_threads,
                 "OpenMP threads (default 1: a batch slice's products run on one thread)")
      ->check(CLI::Range(1, 1024));
  gb->callback([gemm_reps, gemm_threads] { run_gemm_bench_cmd(*gemm_reps, *gemm_threads); });
}

}  // namespace anymorph::tools
