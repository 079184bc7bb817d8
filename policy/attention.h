// Multi-head attention as torch.nn.MultiheadAttention (batch of independent samples, no masks,
// no dropout): packed in-projection q|k|v, per-head softmax(q k^T / sqrt(d_h)) v, out-projection.
// Self-attention projects q, k, v in one GEMM; cross-attention projects q from the queries and
// k|v from the memory. The softmax weights stay in the cache: the backward needs them and
// callers read them out (attention_mean_over_heads). The forward can be shared by a team of
// threads (slices.h), with two syncs: every query needs every key, every row every head.
#pragma once
#include <omp.h>

#include <cmath>
#include <vector>

#include "policy/linear.h"
#include "policy/params.h"
#include "policy/slices.h"
#include "policy/softmax.h"
#include "policy/tensor.h"

namespace anymorph::policy {

template <class T>
struct AttentionCache {
  Buffer<T> q;    // self: q|k|v [B*Nq, 3d]; cross: q [B*Nq, d]
  Buffer<T> kv;   // cross only: k|v [B*Nk, 2d]
  Buffer<T> p;    // softmax weights [B, H, Nq, Nk]
  Buffer<T> ctx;  // heads concatenated [B*Nq, d], the out-projection's input
  int B = 0, Nq = 0, Nk = 0;
  bool self = true;
};

// Backward scratch, shared by all attention layers of a model.
template <class T>
struct AttentionScratch {
  Buffer<T> dctx;  // [B*Nq, d]
  Buffer<T> dq;    // [B*Nq, 3d] (self) or [B*Nq, d] (cross)
  Buffer<T> dkv;   // [B*Nk, 2d]
  Buffer<T> ds;    // [Nq, Nk] per thread
};

namespace detail {
template <class V>
void zero_resize(V& v, std::size_t n) {
  v.resize(n);
  std::fill(v.begin(), v.end(), typename V::value_type(0));
}
}  // namespace detail

// ctx [B*Nq, d] = concat_h softmax(Q_h K_h^T * scale) V_h; p [B, H, Nq, Nk] keeps the weights.
// Q rows have stride ldq, K stride ldk, V stride ldv; head h reads columns [h*dh, (h+1)*dh).
// In a team, each thread takes its share of the (sample, head) pairs: each head's keys and values
// are then packed once.
template <class T>
void attention_core_forward(Matmul mm, T* ctx, T* p, const T* Q, int ldq, const T* K, int ldk,
                            const T* V, int ldv, int B, int Nq, int Nk, int H, int dh,
                            const Team& team = {}) {
  const T scale = T(1) / std::sqrt(static_cast<T>(dh));
  const int d = H * dh, bh0 = team.lo(B * H), bh1 = team.hi(B * H);
  parallel_for(bh1 - bh0, static_cast<long>(bh1 - bh0) * Nq * Nk * dh > 32768, [&](int i) {
    const int bh = bh0 + i;
    const int b = bh / H, h = bh % H;
    const T* q = Q + static_cast<std::size_t>(b) * Nq * ldq + h * dh;  // [Nq, dh]
    const T* k = K + static_cast<std::size_t>(b) * Nk * ldk + h * dh;  // [Nk, dh]
    const T* v = V + static_cast<std::size_t>(b) * Nk * ldv + h * dh;  // [Nk, dh]
    T* s = p + static_cast<std::size_t>(bh) * Nq * Nk;                 // [Nq, Nk]
    gemm<T>(mm.precision, Nq, Nk, dh, scale, q, ldq, 1, k, 1, ldk, false, nullptr, s, Nk);  // q k^T
    softmax_rows(s, Nq, Nk);
    gemm<T>(mm.precision, Nq, dh, Nk, T(1), s, Nk, 1, v, ldv, 1, false, nullptr,
            ctx + static_cast<std::size_t>(b) * Nq * d + h * dh, d);  // p v
  });
}

// Given dctx [B*Nq, d]: dQ += (stride lddq), and when dK is not null dK += and dV += (strides
// lddk, lddv); with accumulate false they are overwritten instead (every element is written once).
// ds is scratch: one [Nq, Nk] block per thread, reused over the (sample, head) pairs (a block
// per pair would stream B H Nq Nk floats through memory for nothing).
template <class T>
void attention_core_backward(Matmul mm, T* dQ, int lddq, T* dK, int lddk, T* dV, int lddv,
                             Buffer<T>& ds, const T* dctx, const T* p, const T* Q, int ldq,
                             const T* K, int ldk, const T* V, int ldv, int B, int Nq, int Nk, int H,
                             int dh, bool accumulate = true) {
  const T scale = T(1) / std::sqrt(static_cast<T>(dh));
  const int d = H * dh;
  const bool worth_it = static_cast<long>(B) * H * Nq * Nk * dh > 32768,
             shared = shares_loop(B * H, worth_it);
  const std::size_t block = static_cast<std::size_t>(Nq) * Nk;
  ds.resize(block * (shared ? omp_get_max_threads() : 1));
  parallel_for(B * H, worth_it, [&](int bh) {
    const int b = bh / H, h = bh % H;
    const T* q = Q + static_cast<std::size_t>(b) * Nq * ldq + h * dh;  // [Nq, dh]
    const T* k = K + static_cast<std::size_t>(b) * Nk * ldk + h * dh;  // [Nk, dh]
    const T* v = V + static_cast<std::size_t>(b) * Nk * ldv + h * dh;  // [Nk, dh]
    const std::size_t po = (static_cast<std::size_t>(b) * H + h) * Nq * Nk;
    const T* pm = p + po;                                                // [Nq, Nk]
    T* g = ds.data() + block * (shared ? omp_get_thread_num() : 0);      // d p, then d scores
    const T* dc = dctx + static_cast<std::size_t>(b) * Nq * d + h * dh;  // [Nq, dh]
    gemm<T>(mm.precision, Nq, Nk, dh, T(1), dc, d, 1, v, 1, ldv, false, nullptr, g,
            Nk);  // dc v^T
    if (dV)       // dV += p^T dc
      gemm<T>(mm.precision, Nk, dh, Nq, T(1), pm, 1, Nk, dc, d, 1, accumulate, nullptr,
              dV + static_cast<std::size_t>(b) * Nk * lddv + h * dh, lddv);
    // softmax backward, with the 1/sqrt(dh) of the scores folded in
    for (int i = 0; i < Nq; ++i) {
      Eigen::Map<Eigen::Array<T, 1, Eigen::Dynamic>> gi(g + static_cast<std::size_t>(i) * Nk, Nk);
      Eigen::Map<const Eigen::Array<T, 1, Eigen::Dynamic>> pi(pm + static_cast<std::size_t>(i) * Nk,
                                                              Nk);
      const T dot = (gi * pi).sum();
      gi = pi * (gi - dot) * scale;
    }
    gemm<T>(mm.precision, Nq, dh, Nk, T(1), g, Nk, 1, k, ldk, 1, accumulate, nullptr,
            dQ + static_cast<std::size_t>(b) * Nq * lddq + h * dh, lddq);  // dQ += g k
    if (dK)                                                                // dK += g^T q
      gemm<T>(mm.precision, Nk, dh, Nq, T(1), g, 1, Nk, q, ldq, 1, accumulate, nullptr,
              dK + static_cast<std::size_t>(b) * Nk * lddk + h * dh, lddk);
  });
}

// Sizes c for B samples of Nq queries attending to Nk keys (self-attention: Nk = Nq).
template <class T>
void mha_size(AttentionCache<T>& c, const AttentionLayout& L, int B, int Nq, int Nk, bool self) {
  const int d = L.d;
  c.B = B;
  c.Nq = Nq;
  c.self = self;
  c.Nk = self ? Nq : Nk;
  const std::size_t Rq = static_cast<std::size_t>(B) * Nq, Rk = static_cast<std::size_t>(B) * c.Nk;
  c.p.resize(static_cast<std::size_t>(B) * L.heads * Nq * c.Nk);
  c.ctx.resize(Rq * d);
  c.q.resize(Rq * (self ? 3 : 1) * d);
  if (!self) c.kv.resize(Rk * 2 * d);
}

// out [B*Nq, d] = MHA(xq [B*Nq, d], xkv [B*Nk, d]) on a cache sized by mha_size (cross-attention:
// xkv is the memory). In a team each thread projects its rows of queries and memory, attends with
// its heads once all keys and values are there, and projects out its rows once all heads are.
template <class T>
void mha_forward_rows(Matmul mm, T* out, AttentionCache<T>& c, const T* xq, const T* xkv,
                      const T* P, const AttentionLayout& L, const Team& team) {
  const int d = L.d, H = L.heads, dh = d / H, B = c.B, Nq = c.Nq, Nk = c.Nk;
  if (c.self) {
    team.rows(B, Nq, [&](std::size_t r, int n) {
      linear_forward(mm, c.q.data() + r * 3 * d, xq + r * d, P, L.qkv(), n);
    });
    team.sync();
    const T* qkv = c.q.data();
    attention_core_forward(mm, c.ctx.data(), c.p.data(), qkv, 3 * d, qkv + d, 3 * d, qkv + 2 * d,
                           3 * d, B, Nq, Nk, H, dh, team);
  } else {
    team.rows(B, Nq, [&](std::size_t r, int n) {
      linear_forward(mm, c.q.data() + r * d, xq + r * d, P, L.q(), n);
    });
    team.rows(B, Nk, [&](std::size_t r, int n) {
      linear_forward(mm, c.kv.data() + r * 2 * d, xkv + r * d, P, L.kv(), n);
    });
    team.sync();
    const T* kv = c.kv.data();
    attention_core_forward(mm, c.ctx.data(), c.p.data(), c.q.data(), d, kv, 2 * d, kv + d, 2 * d, B,
                           Nq, Nk, H, dh, team);
  }
  team.sync();  // a row's heads come from different threads
  team.rows(B, Nq, [&](std::size_t r, int n) {
    linear_forward(mm, out + r * d, c.ctx.data() + r * d, P, L.out(), n);
  });
}

// out [B*Nq, d] = MHA(xq [B*Nq, d], xkv [B*Nk, d]); xkv == nullptr means self-attention (Nk = Nq).
template <class T>
void mha_forward(Matmul mm, T* out, AttentionCache<T>& c, const T* xq, const T* xkv, const T* P,
                 const AttentionLayout& L, int B, int Nq, int Nk) {
  mha_size(c, L, B, Nq, Nk, xkv == nullptr);
  mha_forward_rows(mm, out, c, xq, xkv, P, L, Team{});
}

// dxq [B*Nq, d] += d/dxq. Cross-attention: dxkv [B*Nk, d] += d/dxkv unless dxkv is null (the
// memory's gradient is not wanted). dP (nullable) accumulates the parameter gradients.
template <class T>
void mha_backward(Matmul mm, T* dxq, T* dxkv, T* dP, const T* dout, const AttentionCache<T>& c,
                  const T* xq, const T* xkv, const T* P, const AttentionLayout& L,
                  AttentionScratch<T>& s) {
  const int d = L.d, H = L.heads, dh = d / H, B = c.B, Nq = c.Nq, Nk = c.Nk;
  const std::size_t Rq = static_cast<std::size_t>(B) * Nq, Rk = static_cast<std::size_t>(B) * Nk;
  // Fresh scratch is overwritten, not zeroed and accumulated into.
  s.dctx.resize(Rq * d);
  linear_backward(mm, s.dctx.data(), dP, dout, c.ctx.data(), P, L.out(), static_cast<int>(Rq),
                  false);
  if (c.self) {
    s.dq.resize(Rq * 3 * d);
    T* dqkv = s.dq.data();
    const T* qkv = c.q.data();
    attention_core_backward(mm, dqkv, 3 * d, dqkv + d, 3 * d, dqkv + 2 * d, 3 * d, s.ds,
                            s.dctx.data(), c.p.data(), qkv, 3 * d, qkv + d, 3 * d, qkv + 2 * d,
                            3 * d, B, Nq, Nk, H, dh, false);
    linear_backward(mm, dxq, dP, dqkv, xq, P, L.qkv(), static_cast<int>(Rq));
  } else {
    const bool need_kv = dxkv != nullptr || dP != nullptr;
    s.dq.resize(Rq * d);
    if (need_kv) s.dkv.resize(Rk * 2 * d);
    T* dkv = need_kv ? s.dkv.data() : nullptr;
    const T* kv = c.kv.data();
    attention_core_backward(mm, s.dq.data(), d, dkv, 2 * d, dkv ? dkv + d : nullptr, 2 * d, s.ds,
                            s.dctx.data(), c.p.data(), c.q.data(), d, kv, 2 * d, kv + d, 2 * d, B,
                            Nq, Nk, H, dh, false);
    linear_backward(mm, dxq, dP, s.dq.data(), xq, P, L.q(), static_cast<int>(Rq));
    if (need_kv) linear_backward(mm, dxkv, dP, dkv, xkv, P, L.kv(), static_cast<int>(Rk));
  }
}

// out [B, Nq, Nk] = mean over heads of the softmax weights (PyTorch's need_weights=True result).
template <class T>
void attention_mean_over_heads(T* out, const AttentionCache<T>& c, int H) {
  const std::size_t n = static_cast<std::size_t>(c.Nq) * c.Nk;
  for (int b = 0; b < c.B; ++b) {
    T* o = out + b * n;
    for (std::size_t i = 0; i < n; ++i) o[i] = 0;
    for (int h = 0; h < H; ++h) {
      const T* ph = c.p.data() + (static_cast<std::size_t>(b) * H + h) * n;
      for (std::size_t i = 0; i < n; ++i) o[i] += ph[i];
    }
    for (std::size_t i = 0; i < n; ++i) o[i] /= H;
  }
}

}  // namespace anymorph::policy
