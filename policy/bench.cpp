#include "policy/bench.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <functional>
#include <numeric>
#include <vector>

#include "policy/optim.h"
#include "policy/rng.h"

namespace anymorph::policy {

double encoder_flops(const ModelConfig& c, int B, int Ns) {
  const double R = static_cast<double>(B) * Ns, d = c.d_model;
  const double per_layer = 2 * R * d * (3 * d + d + 2 * c.ff)  // in/out projections, FF
                           + 2 * 2 * B * static_cast<double>(Ns) * Ns * d;  // QK^T and PV
  return 2 * R * (c.D + c.M) * d + c.layers * per_layer;
}

double decoder_flops(const ModelConfig& c, Kind kind, int B, int Ns, int Na) {
  const double Ra = static_cast<double>(B) * Na, Rs = static_cast<double>(B) * Ns, d = c.d_model;
  const double per_layer = 2 * Ra * d * (3 * d + d) + 4 * Ra * Na * d  // self-attention
                           + 2 * Ra * d * 2 * d + 2 * Rs * d * 2 * d   // cross: q, out; k|v
                           + 4 * Ra * Ns * d                           // cross QK^T, PV
                           + 2 * Ra * d * 2 * c.ff;                    // FF
  const double in = c.D + (kind == Kind::Critic ? c.M : 0);
  return 2 * Ra * in * d + c.layers * per_layer + 2 * Ra * (c.D + d);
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
  Td3Unit(const ModelConfig& cfg, int B, int Ns, int Na)
      : actor(cfg, Kind::Actor),
        actor_t(cfg, Kind::Actor),
        q1(cfg, Kind::Critic),
        q2(cfg, Kind::Critic),
        q1t(cfg, Kind::Critic),
        q2t(cfg, Kind::Critic),
        opt_a(actor.params().size(), AdamConfig{5e-5}),
        opt_c(q1.params().size() + q2.params().size(), AdamConfig{5e-5}),
        B(B),
        Ns(Ns),
        Na(Na),
        rng(7) {
    uint64_t seed = 1;
    for (Model<float>* m : {&actor, &actor_t, &q1, &q2, &q1t, &q2t}) m->init(seed++);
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

  void critic_step() {
    const std::size_t n = y.size();
    // target: y = r + 0.99 min(q1t, q2t)(s2, clip(actor_t(s2) + clip(noise)))
    actor_t.forward(ws_at, {obs, act, s2.data(), nullptr, B}, a2.data());
    for (std::size_t i = 0; i < n; ++i) {
      const float noise = std::clamp(0.2f * static_cast<float>(rng.normal()), -0.5f, 0.5f);
      a2[i] = std::clamp(a2[i] + noise, -1.f, 1.f);
    }
    q1t.forward(ws_q1t, {obs, act, s2.data(), a2.data(), B}, qt1.data());
    q2t.forward(ws_q2t, {obs, act, s2.data(), a2.data(), B}, qt2.data());
    for (std::size_t i = 0; i < n; ++i) y[i] = r[i / Na] + 0.99f * std::min(qt1[i], qt2[i]);
    // loss = mean((q1 - y)^2) + mean((q2 - y)^2)
    q1.forward(ws_q1, {obs, act, s.data(), a.data(), B}, q1v.data());
    q2.forward(ws_q2, {obs, act, s.data(), a.data(), B}, q2v.data());
    for (std::size_t i = 0; i < n; ++i) {
      dq1[i] = 2.f * (q1v[i] - y[i]) / static_cast<float>(n);
      dq2[i] = 2.f * (q2v[i] - y[i]) / static_cast<float>(n);
    }
    q1.zero_grad();
    q2.zero_grad();
    q1.backward(ws_q1, dq1.data(), {});
    q2.backward(ws_q2, dq2.data(), {});
    clip_grad_norm<float>({q1.grads(), q2.grads()}, 0.1);
    opt_c.step({{q1.params(), q1.grads()}, {q2.params(), q2.grads()}});
  }

  void actor_step() {
    // loss = -mean(q1(s, actor(s))): q1's backward gives d(action) only (no q1 weight
    // gradients, no pass through q1's encoder, which never sees the action).
    actor.forward(ws_a, {obs, act, s.data(), nullptr, B}, api.data());
    q1.forward(ws_q1, {obs, act, s.data(), api.data(), B}, q1v.data());
    std::fill(dq1.begin(), dq1.end(), -1.f / static_cast<float>(dq1.size()));
    std::fill(da.begin(), da.end(), 0.f);
    q1.backward(ws_q1, dq1.data(), {false, nullptr, da.data()});
    actor.zero_grad();
    actor.backward(ws_a, da.data(), {});
    clip_grad_norm<float>({actor.grads()}, 0.1);
    opt_a.step({{actor.params(), actor.grads()}});
    polyak_update<float>(actor_t.params(), actor.params(), 0.046);
    polyak_update<float>(q1t.params(), q1.params(), 0.046);
    polyak_update<float>(q2t.params(), q2.params(), 0.046);
  }

  Model<float> actor, actor_t, q1, q2, q1t, q2t;
  Adam<float> opt_a, opt_c;
  Workspace<float> ws_a, ws_at, ws_q1, ws_q2, ws_q1t, ws_q2t;
  int B, Ns, Na;
  Rng rng;
  std::vector<int64_t> obs, act;
  std::vector<float> s, s2, a, r, a2, y, q1v, q2v, qt1, qt2, dq1, dq2, api, da;
};

}  // namespace

PolicyBenchResult run_policy_bench(const PolicyBenchOptions& o) {
  PolicyBenchResult res;
  res.threads = o.threads > 0 ? o.threads : omp_get_num_procs();
  omp_set_num_threads(res.threads);
  const int B = o.batch, Ns = o.n_obs, Na = o.n_act;
  const ModelConfig& c = o.config;

  Model<float> actor(c, Kind::Actor);
  actor.init(0);
  std::vector<int64_t> obs(Ns), act(Na);
  std::iota(obs.begin(), obs.end(), 0);
  std::iota(act.begin(), act.end(), 0);
  Rng rng(0);
  std::vector<float> state(static_cast<std::size_t>(B) * Ns), out(static_cast<std::size_t>(B) * Na),
      ones(out.size(), 1.f);
  for (float& x : state) x = static_cast<float>(rng.normal());
  Workspace<float> ws, ws1;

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

  res.actor_fwd_b100_ms = median_ms(o.reps, [&] {
    actor.forward(ws, {obs, act, state.data(), nullptr, B}, out.data());
  });
  res.actor_fwdbwd_b100_ms = median_ms(o.reps, [&] {
    actor.forward(ws, {obs, act, state.data(), nullptr, B}, out.data());
    actor.zero_grad();
    actor.backward(ws, ones.data(), {});
  });
  res.actor_fwd_b1_ms = median_ms(20 * o.reps, [&] {
    actor.forward(ws1, {obs, act, state.data(), nullptr, 1}, out.data());
  });
  if (o.td3) {
    Td3Unit td3(c, B, Ns, Na);
    res.td3_unit_ms = median_ms(std::max(3, o.reps / 2), [&] {
      td3.critic_step();
      td3.critic_step();
      td3.actor_step();
    });
  }
  return res;
}

}  // namespace anymorph::policy
