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
#include "policy/nn/optim.h"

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

// torch_ref.py td3_timing: actor, actor_t, q1, q2, q1t, q2t; Adam(lr 5e-5) on the actor and on
// q1+q2 together; clip 0.1; tau 0.046; discount 0.99; policy noise 0.2 clipped to 0.5.
struct Td3Unit {
  Td3Unit(const NetworkSpec& spec, int B, int Ns, int Na, const std::vector<int>& parent,
          const std::vector<int>& motor_body, MatmulPrecision mm)
      : actor_p(make_network<float>(spec, Kind::Actor)),
        actor_tp(make_network<float>(spec, Kind::Actor)),
        q1p(make_network<float>(spec, Kind::Critic)),
        q2p(make_network<float>(spec, Kind::Critic)),
        q1tp(make_network<float>(spec, Kind::Critic)),
        q2tp(make_network<float>(spec, Kind::Critic)),
        actor(*actor_p),
        actor_t(*actor_tp),
        q1(*q1p),
        q2(*q2p),
        q1t(*q1tp),
        q2t(*q2tp),
        opt_a(actor.params().size(), AdamConfig{5e-5}),
        opt_c(q1.params().size() + q2.params().size(), AdamConfig{5e-5}),
        ws_a(actor.make_workspace()),
        ws_at(actor.make_workspace()),
        ws_q1(q1.make_workspace()),
        ws_q2(q1.make_workspace()),
        ws_q1t(q1.make_workspace()),
        ws_q2t(q1.make_workspace()),
        B(B),
        Ns(Ns),
        Na(Na),
        parent(parent),
        motor_body(motor_body),
        rng(7) {
    uint64_t seed = 1;
    for (Network<float>* m : {&actor, &actor_t, &q1, &q2, &q1t, &q2t}) {
      m->init(seed++);
      m->set_matmul_precision(mm);
    }
    obs.resize(Ns);
    act.resize(Na);
    std::iota(obs.begin(), obs.end(), 0);
    std::iota(act.begin(), act.end(), 0);
    auto fill = [&](std::vector<float>& v, std::size_t n, bool uniform) {
      v.resize(n);
      for (float& x : v) x = static_cast<float>(uniform ? rng.uniform(-1, 1) : rng.normal());
    };
    fill(s, static_cast<std::size_t>(B) * Ns, false);
    fill(s2, static_cast<std::size_t>(B) * Ns, false);
    fill(a, static_cast<std::size_t>(B) * Na, true);
    fill(r, B, false);
    const std::size_t n = static_cast<std::size_t>(B) * Na;
    for (auto* v : {&a2, &y, &q1v, &q2v, &qt1, &qt2, &dq1, &dq2, &api, &da}) v->resize(n);
  }

  NetInputs<float> in(const std::vector<float>& st, const float* action) const {
    return {obs, act, {parent, motor_body}, st.data(), action, B};
  }

  void critic_step() {
    const std::size_t n = y.size();
    // target: y = r + 0.99 min(q1t, q2t)(s2, clip(actor_t(s2) + clip(noise)))
    actor_t.forward(*ws_at, in(s2, nullptr), a2.data());
    for (std::size_t i = 0; i < n; ++i) {
      const float noise = std::clamp(0.2f * static_cast<float>(rng.normal()), -0.5f, 0.5f);
      a2[i] = std::clamp(a2[i] + noise, -1.f, 1.f);
    }
    q1t.forward(*ws_q1t, in(s2, a2.data()), qt1.data());
    q2t.forward(*ws_q2t, in(s2, a2.data()), qt2.data());
    for (std::size_t i = 0; i < n; ++i) y[i] = r[i / Na] + 0.99f * std::min(qt1[i], qt2[i]);
    // loss = mean((q1 - y)^2) + mean((q2 - y)^2)
    q1.forward(*ws_q1, in(s, a.data()), q1v.data());
    q2.forward(*ws_q2, in(s, a.data()), q2v.data());
    for (std::size_t i = 0; i < n; ++i) {
      dq1[i] = 2.f * (q1v[i] - y[i]) / static_cast<float>(n);
      dq2[i] = 2.f * (q2v[i] - y[i]) / static_cast<float>(n);
    }
    q1.zero_grad();
    q2.zero_grad();
    q1.backward(*ws_q1, dq1.data(), {});
    q2.backward(*ws_q2, dq2.data(), {});
    clip_grad_norm<float>({q1.grads(), q2.grads()}, 0.1);
    opt_c.step({{q1.params(), q1.grads()}, {q2.params(), q2.grads()}});
  }

  void actor_step() {
    // loss = -mean(q1(s, actor(s))): q1's backward gives d(action) only (no q1 weight
    // gradients, no pass through q1's encoder, which never sees the action).
    actor.forward(*ws_a, in(s, nullptr), api.data());
    q1.forward(*ws_q1, in(s, api.data()), q1v.data());
    std::fill(dq1.begin(), dq1.end(), -1.f / static_cast<float>(dq1.size()));
    std::fill(da.begin(), da.end(), 0.f);
    q1.backward(*ws_q1, dq1.data(), {false, nullptr, da.data()});
    actor.zero_grad();
    actor.backward(*ws_a, da.data(), {});
    clip_grad_norm<float>({actor.grads()}, 0.1);
    opt_a.step({{actor.params(), actor.grads()}});
    polyak_update<float>(actor_t.params(), actor.params(), 0.046);
    polyak_update<float>(q1t.params(), q1.params(), 0.046);
    polyak_update<float>(q2t.params(), q2.params(), 0.046);
  }

  std::unique_ptr<Network<float>> actor_p, actor_tp, q1p, q2p, q1tp, q2tp;
  Network<float>&actor, &actor_t, &q1, &q2, &q1t, &q2t;
  Adam<float> opt_a, opt_c;
  std::unique_ptr<NetWorkspace> ws_a, ws_at, ws_q1, ws_q2, ws_q1t, ws_q2t;
  int B, Ns, Na;
  std::vector<int> parent, motor_body;
  core::Rng rng;
  std::vector<int64_t> obs, act;
  std::vector<float> s, s2, a, r, a2, y, q1v, q2v, qt1, qt2, dq1, dq2, api, da;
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
    res.td3_unit_ms = median_ms(std::max(3, o.reps / 2), [&] {
      td3.critic_step();
      td3.critic_step();
      td3.actor_step();
    });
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
