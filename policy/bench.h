// `anymorph bench policy`: timings of the actor and of one TD3 unit of work (two critic updates
// and one actor update with the token critic, as torch_ref.py's td3 timing) at a given size.
#pragma once
#include <string>

#include "policy/model.h"

namespace anymorph::policy {

struct PolicyBenchOptions {
  ModelConfig config = ModelConfig::paper();
  int n_obs = 133;  // cheetah_7_full's N_S
  int n_act = 6;    // and N_A
  int batch = 100;
  int reps = 5;     // timed repetitions per measurement (median reported); batch 1 uses 20x
  int threads = 0;  // 0: all cores (omp_get_num_procs)
  bool td3 = true;  // include the TD3 unit (the slowest measurement)
};

struct PolicyBenchResult {
  int threads = 0;
  double actor_fwd_b100_ms = 0, actor_fwdbwd_b100_ms = 0, actor_fwd_b1_ms = 0, td3_unit_ms = 0;
  // model FLOPs (2 m n k per GEMM, attention included) of each measurement
  double actor_fwd_flops = 0, actor_fwdbwd_flops = 0, actor_fwd_b1_flops = 0, td3_unit_flops = 0;
};

PolicyBenchResult run_policy_bench(const PolicyBenchOptions& opt);

// FLOPs of one forward of the encoder side (obs_proj + encoder) and of the decoder side
// (act_proj + decoder + head), counting the GEMMs of projections and attention.
double encoder_flops(const ModelConfig& c, int B, int Ns);
double decoder_flops(const ModelConfig& c, Kind kind, int B, int Ns, int Na);

}  // namespace anymorph::policy
