// `anymorph bench policy`: timings of the actor and of one TD3 unit of work (two critic updates
// and one actor update of rl::Td3Learner, as torch_ref.py's td3 timing) at a given size, for any
// model family. The baselines run on cheetah_7_full's body tree (7 bodies, 6 motors) at the
// default sizes, on a chain of N_S / 19 bodies otherwise.
#pragma once
#include <string>
#include <vector>

#include "policy/models/anymorph.h"
#include "policy/models/families.h"

namespace anymorph::policy {

struct PolicyBenchOptions {
  std::string model = "anymorph";                        // anymorph, amorpheus or smp
  ModelConfig config = ModelConfig::paper();             // AnyMorph's sizes
  AmorpheusConfig amorpheus = AmorpheusConfig::paper();  // Amorpheus's
  SmpConfig smp = SmpConfig::paper();                    // SMP's (max_children 2: cheetah)
  int n_obs = 133;                                       // cheetah_7_full's N_S
  int n_act = 6;                                         // and N_A
  int batch = 100;
  int reps = 5;     // timed repetitions per measurement (median reported); batch 1 uses 20x
  int threads = 0;  // 0: all cores (omp_get_num_procs)
  MatmulPrecision matmul = MatmulPrecision::highest;  // gemm.h: highest float, medium bf16
  // which measurements to run (profiling one of them: `--only`)
  bool fwd = true, fwdbwd = true, fwd_b1 = true;
  bool td3 = true;  // the TD3 unit (the slowest measurement)
};

struct PolicyBenchResult {
  int threads = 0;
  bool bf16 = false;  // the products really ran on bfloat16 operands (medium, and available)
  double actor_fwd_b100_ms = 0, actor_fwdbwd_b100_ms = 0, actor_fwd_b1_ms = 0, td3_unit_ms = 0;
  // model FLOPs (2 m n k per GEMM, attention included) of each measurement
  double actor_fwd_flops = 0, actor_fwdbwd_flops = 0, actor_fwd_b1_flops = 0, td3_unit_flops = 0;
  // What one synchronisation of AnyMorph's batch-1 team costs (team_sync_us), measured just
  // before the batch-1 timing; 0 on one thread and for the baselines. On a VM it follows where the
  // vCPUs sit (bench/cores_probe.cpp), and the batch-1 forward syncs its threads every layer.
  double team_sync_us = 0;
};

PolicyBenchResult run_policy_bench(const PolicyBenchOptions& opt);

// Microseconds one SpinBarrier wait of `threads` OpenMP threads takes (median of 5 runs of
// `waits` waits each, opening the parallel region included): the cost of each sync in a batch-1
// team (slices.h). 0 for one thread.
double team_sync_us(int threads, int waits = 20000);

// cheetah_7_full's tree for N_S = 133, N_A = 6; otherwise a chain of n_obs / 19 bodies whose
// bodies 1..n_act carry the motors. Throws when n_obs is not a multiple of 19 or n_act too large.
void bench_limbs(int n_obs, int n_act, std::vector<int>& parent, std::vector<int>& motor_body);
// FLOPs of one forward of a baseline (the GEMMs of its layers), batch B over the given tree.
double baseline_flops(const PolicyBenchOptions& o, Kind kind, int B,
                      const std::vector<int>& parent);

// FLOPs of one forward of the encoder side (obs_proj + encoder) and of the decoder side
// (act_proj + decoder + head), counting the GEMMs of projections and attention as computed (the
// cross-attention folded onto the queries where that is cheaper, attention.h).
double encoder_flops(const ModelConfig& c, int B, int Ns);
double decoder_flops(const ModelConfig& c, Kind kind, int B, int Ns, int Na);

// `anymorph bench gemm`: one thread, the product shapes of the paper-size model on cheetah_7_full
// (one thread's slice of a batch-100 update: 50 samples x 133 tokens), each timed at both matmul
// precisions in alternation. Where the policy's time goes, product by product.
struct GemmBenchRow {
  std::string name;   // e.g. "q|k|v projection x W^T"
  int M, N, K;        // per call
  int calls;          // per timed repetition (the attention products run per sample and head)
  double highest_ms;  // median per repetition
  double medium_ms;
  double flops;  // per repetition
};
std::vector<GemmBenchRow> run_gemm_bench(int reps);

}  // namespace anymorph::policy
