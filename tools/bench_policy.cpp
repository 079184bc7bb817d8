#include "tools/bench_policy.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <functional>
#include <numeric>
#include <stdexcept>
#include <vector>

#include "core/rng.h"
#include "morphologies/tokens.h"
#include "policy/exec/slices.h"
#include "rl/td3.h"

namespace anymorph::policy {

double encoder_flops(const ModelConfig& c, int B, int Ns) {
  const double R = static_cast<double>(B) * Ns, d = c.d_model;
  const double per_layer = 2 * R * d * (3 * d + d + 2 * c.ff)  // in/out projections, FF
                           + 2 * 2 * B * static_cast<double>(Ns) * Ns * d;  // QK^T and PV
  return 2 * R * (c.D + c.M) * d + c.layers * per_layer;
}

double decoder_flops(const ModelConfig& c, Kind kind, int B, int Ns, int Na) {
  const double Ra = static_cast<double>(B) * Na, Rs = static_cast<double>(B) * Ns, d = c.d_model;
  // the cross-attention as computed (attention.h): k and v folded onto the queries, or projected
  const double cross = fold_is_cheaper(c.d_model, c.heads, Na, Ns)
                           ? 2 * Ra * d * 2 * d + 4 * c.heads * Ra * Ns * d  // q Wk_h, u Wv_h^T
                           : 2 * Rs * d * 2 * d + 4 * Ra * Ns * d;           // k|v; QK^T, PV
  const double per_layer = 2 * Ra * d * (3 * d + d) + 4 * Ra * Na * d        // self-attention
                           + 2 * Ra * d * 2 * d + cross  // cross: q, out; the rest
                           + 2 * Ra * d * 2 * c.ff;      // FF
  const double in = c.D + (kind == Kind::Critic ? c.M : 0);
  return 2 * Ra * in * d + c.layers * per_layer + 2 * Ra * (c.D + d);
}

void bench_limbs(int n_obs, int n_act, std::vector<int>& parent, std::vector<int>& motor_body) {
  if (n_obs % morph::kObsPerBody != 0)
    throw std::invalid_argument("bench: N_S must be 19 per body for a baseline");
  const int nb = n_obs / morph::kObsPerBody;
  if (n_act < 1 || n_act > nb - 1)
    throw std::invalid_argument("bench: N_A must be in [1, N_S / 19 - 1] for a baseline");
  if (nb == 7 && n_act == 6) {
    parent = {-1, 0, 1, 2, 0, 4, 5};  // torso; bthigh, bshin, bfoot; fthigh, fshin, ffoot
  } else {
    parent.resize(nb);
    for (int b = 0; b < nb; ++b) parent[b] = b - 1;
  }
  motor_body.resize(n_act);
  std::iota(motor_body.begin(), motor_body.end(), 1);
}

double baseline_flops(const PolicyBenchOptions& o, Kind kind, int B,
                      const std::vector<int>& parent) {
  const double nb = static_cast<double>(parent.size()), R = B * nb;
  const double in = morph::kObsPerBody + (kind == Kind::Critic ? 1 : 0);
  if (o.model == "amorpheus") {
    const AmorpheusConfig& c = o.amorpheus;
    const double d = c.d_model;
    const double per_layer = 2 * R * d * (4 * d + 2 * c.ff) + 4 * B * nb * nb * d;
    return 2 * R * in * d + c.layers * per_layer + 2 * R * (d + in);
  }
  const SmpConfig& c = o.smp;
  const std::vector<int> kids = child_counts(parent);
  double parents = 0;
  for (int k : kids) parents += k > 0;
  const double C = c.max_children, up = c.up_hidden, m = c.msg;
  const double upward = 2 * R * (in * up + (up + m * C) * up + up * m);
  const double mlp = 2 * m * c.hidden1 + double(c.hidden1) * c.hidden2;
  return upward + 2 * R * (mlp + c.hidden2) + 2 * B * parents * (mlp + c.hidden2 * m * C);
}

namespace {

double median_ms(int reps, const std::function<void()>& f) {
  f();  // warm-up: buffers reach their steady size
  std::vector<double> ts;
  for (int i = 0; i < reps; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    f();
    ts.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(ts.begin(), ts.end());
  return ts[ts.size() / 2];
}

// torch_ref.py td3_timing, the anchor the PyTorch ratio compares with: two critic updates and
// one actor update of rl::Td3Learner's own code (Td3Learner::update) on one minibatch of random
// states, actions and rewards, filled once. The anchor's settings are pinned here rather than
// taken from Td3Config's defaults: the model's own critic (AnyMorph: the token critic), Adam
// lr 5e-5 on the actor and on q1+q2 together, gradient clip 0.1, tau 0.046, discount 0.99,
// policy noise 0.2 clipped to 0.5, an actor update every second critic update.
rl::Td3Config anchor_config(const std::string& family, int B, MatmulPrecision mm) {
  rl::Td3Config c;
  c.model = family;
  c.critic = "";
  c.seed = 0;
  c.batch_size = B;
  c.discount = 0.99;
  c.tau = 0.046;
  c.policy_noise = 0.2;
  c.noise_clip = 0.5;
  c.policy_freq = 2;
  c.lr = 5e-5;
  c.grad_clip = 0.1;
  c.matmul_precision = matmul_precision_name(mm);
  return c;
}

struct Td3Unit {
  Td3Unit(const NetworkSpec& spec, int B, int Ns, int Na, const std::vector<int>& parent,
          const std::vector<int>& motor_body, MatmulPrecision mm)
      : learner(anchor_config(spec.family, B, mm), spec) {
    morph.name = "bench";
    morph.obs_ids.resize(Ns);
    morph.act_ids.resize(Na);
    std::iota(morph.obs_ids.begin(), morph.obs_ids.end(), 0);
    std::iota(morph.act_ids.begin(), morph.act_ids.end(), 0);
    morph.parent = parent;
    morph.motor_body = motor_body;
    core::Rng rng(7);
    auto fill = [&](std::vector<float>& v, std::size_t n, bool uniform) {
      v.resize(n);
      for (float& x : v) x = static_cast<float>(uniform ? rng.uniform(-1, 1) : rng.normal());
    };
    batch.size = B;
    fill(batch.obs, static_cast<std::size_t>(B) * Ns, false);
    fill(batch.next_obs, static_cast<std::size_t>(B) * Ns, false);
    fill(batch.act, static_cast<std::size_t>(B) * Na, true);
    fill(batch.reward, B, false);
    batch.not_done.assign(B, 1.f);  // as the anchor: no terminal states
  }

  // critic; critic, actor and targets (the learner's update counter starts even)
  void run() {
    learner.update(morph, batch, stats);
    learner.update(morph, batch, stats);
  }

  rl::Td3Learner learner;
  rl::MorphSpec morph;
  rl::Batch batch;
  rl::UpdateStats stats;
};

}  // namespace

double team_sync_us(int threads, int waits) {
  if (threads < 2 || waits < 1) return 0;
  const double ms = median_ms(5, [&] {
    SpinBarrier barrier;
#pragma omp parallel num_threads(threads)
    {
#pragma omp single
      barrier.init(omp_get_num_threads());  // the single's own barrier publishes it
      const int t = omp_get_thread_num();
      for (int i = 0; i < waits; ++i) barrier.wait(t);
    }
  });
  return ms * 1e3 / waits;
}

PolicyBenchResult run_policy_bench(const PolicyBenchOptions& o) {
  PolicyBenchResult res;
  res.threads = o.threads > 0 ? o.threads : omp_get_num_procs();
  omp_set_num_threads(res.threads);
  const int B = o.batch, Ns = o.n_obs, Na = o.n_act;
  const ModelConfig& c = o.config;
  NetworkSpec spec;
  spec.family = o.model;
  spec.anymorph = c;
  spec.amorpheus = o.amorpheus;
  spec.smp = o.smp;
  std::vector<int> parent, motor_body;
  if (o.model != "anymorph") bench_limbs(Ns, Na, parent, motor_body);

  const std::unique_ptr<Network<float>> actor_p = make_network<float>(spec, Kind::Actor);
  Network<float>& actor = *actor_p;
  actor.init(0);
  actor.set_matmul_precision(o.matmul);
  res.bf16 = bf16_products(o.matmul);
  std::vector<int64_t> obs(Ns), act(Na);
  std::iota(obs.begin(), obs.end(), 0);
  std::iota(act.begin(), act.end(), 0);
  core::Rng rng(0);
  std::vector<float> state(static_cast<std::size_t>(B) * Ns), out(static_cast<std::size_t>(B) * Na),
      ones(out.size(), 1.f);
  for (float& x : state) x = static_cast<float>(rng.normal());
  const std::unique_ptr<NetWorkspace> wsp = actor.make_workspace(), ws1p = actor.make_workspace();
  NetWorkspace &ws = *wsp, &ws1 = *ws1p;
  const LimbView limbs{parent, motor_body};

  if (o.model == "anymorph") {
    const double fa = encoder_flops(c, B, Ns) + decoder_flops(c, Kind::Actor, B, Ns, Na);
    const double fa1 = encoder_flops(c, 1, Ns) + decoder_flops(c, Kind::Actor, 1, Ns, Na);
    const double fc = encoder_flops(c, B, Ns) + decoder_flops(c, Kind::Critic, B, Ns, Na);
    res.actor_fwd_flops = fa;
    res.actor_fwdbwd_flops = 3 * fa;
    res.actor_fwd_b1_flops = fa1;
    // 2 x (actor_t + 2 target critics + 2 critics fwd, 2 critic bwd) + actor fwd/bwd + q1 fwd +
    // q1's decoder-only input backward (about one decoder forward).
    res.td3_unit_flops =
        2 * (fa + 4 * fc + 2 * 2 * fc) + 3 * fa + fc + decoder_flops(c, Kind::Critic, B, Ns, Na);
  } else {
    const double fa = baseline_flops(o, Kind::Actor, B, parent);
    const double fc = baseline_flops(o, Kind::Critic, B, parent);
    res.actor_fwd_flops = fa;
    res.actor_fwdbwd_flops = 3 * fa;
    res.actor_fwd_b1_flops = baseline_flops(o, Kind::Actor, 1, parent);
    // as above, but the critic's d(action) needs its whole backward (the action enters at the
    // bottom): 2 x (actor_t + 4 critic fwd + 2 critic bwd) + actor fwd/bwd + q1 fwd/bwd
    res.td3_unit_flops = 2 * (fa + 4 * fc + 2 * 2 * fc) + 3 * fa + 3 * fc;
  }

  if (o.fwd)
    res.actor_fwd_b100_ms = median_ms(o.reps, [&] {
      actor.forward(ws, {obs, act, limbs, state.data(), nullptr, B}, out.data());
    });
  if (o.fwdbwd)
    res.actor_fwdbwd_b100_ms = median_ms(o.reps, [&] {
      actor.forward(ws, {obs, act, limbs, state.data(), nullptr, B}, out.data());
      actor.zero_grad();
      actor.backward(ws, ones.data(), {});
    });
  if (o.fwd_b1) {
    // the moment's cost of the syncs of AnyMorph's batch-1 team (the baselines run batch 1 alone)
    if (o.model == "anymorph") res.team_sync_us = team_sync_us(res.threads);
    res.actor_fwd_b1_ms = median_ms(20 * o.reps, [&] {
      actor.forward(ws1, {obs, act, limbs, state.data(), nullptr, 1}, out.data());
    });
  }
  if (o.td3) {
    Td3Unit td3(spec, B, Ns, Na, parent, motor_body, o.matmul);
    res.td3_unit_ms = median_ms(std::max(3, o.reps / 2), [&] { td3.run(); });
  }
  return res;
}

std::vector<GemmBenchRow> run_gemm_bench(int reps) {
  // Operand layouts as the layers call gemm (linear.h, attention.h): strides (rows, columns).
  struct Shape {
    const char* name;
    int M, N, K, calls;
    long a_rs, a_cs, b_rs, b_cs;
  };
  const int R = 50 * 133, d = 128, ff = 256, Ns = 133, dh = 64;
  const Shape shapes[] = {
      {"q|k|v projection x W^T", R, 3 * d, d, 1, d, 1, 1, d},
      {"feed-forward in x W^T", R, ff, d, 1, d, 1, 1, d},
      {"feed-forward out x W^T", R, d, ff, 1, ff, 1, 1, ff},
      {"input gradient dy W (q|k|v)", R, d, 3 * d, 1, 3 * d, 1, d, 1},
      {"weight gradient dy^T x (q|k|v)", 3 * d, d, R, 1, 1, 3 * d, d, 1},
      {"scores q k^T, per sample and head", Ns, Ns, dh, 100, 3 * d, 1, 1, 3 * d},
      {"context p v, per sample and head", Ns, dh, Ns, 100, Ns, 1, 3 * d, 1},
      {"batch 1: q|k|v projection", Ns, 3 * d, d, 1, d, 1, 1, d},
  };
  core::Rng rng(3);
  std::vector<GemmBenchRow> rows;
  for (const Shape& s : shapes) {
    // Operands sized for their strides; the per-head products walk through `calls` different
    // operand blocks, as the attention does over a slice's samples.
    auto extent = [&](long rows, long cols, long rs, long cs) {  // elements one operand spans
      return static_cast<std::size_t>((rows - 1) * rs + (cols - 1) * cs + 1) * s.calls;
    };
    const std::size_t a_n = extent(s.M, s.K, s.a_rs, s.a_cs),
                      b_n = extent(s.K, s.N, s.b_rs, s.b_cs);
    std::vector<float> A(a_n), B(b_n), C(static_cast<std::size_t>(s.M) * s.N * s.calls);
    for (float& x : A) x = static_cast<float>(rng.normal());
    for (float& x : B) x = static_cast<float>(rng.normal());
    const std::size_t a_step = a_n / s.calls, b_step = b_n / s.calls,
                      c_step = static_cast<std::size_t>(s.M) * s.N;
    auto run = [&](MatmulPrecision mm) {
      return [&, mm] {
        for (int c = 0; c < s.calls; ++c)
          gemm<float>(mm, s.M, s.N, s.K, 1.f, A.data() + c * a_step, s.a_rs, s.a_cs,
                      B.data() + c * b_step, s.b_rs, s.b_cs, false, nullptr, C.data() + c * c_step,
                      s.N);
      };
    };
    GemmBenchRow row{s.name, s.M, s.N, s.K, s.calls, 0, 0, 2.0 * s.M * s.N * s.K * s.calls};
    // alternate the two precisions so that both see the same machine state
    std::vector<double> hi, med;
    for (int r = 0; r < 3; ++r) {
      hi.push_back(median_ms(reps, run(MatmulPrecision::highest)));
      med.push_back(median_ms(reps, run(MatmulPrecision::medium)));
    }
    std::sort(hi.begin(), hi.end());
    std::sort(med.begin(), med.end());
    row.highest_ms = hi[1];
    row.medium_ms = med[1];
    rows.push_back(row);
  }
  return rows;
}

}  // namespace anymorph::policy
