// Multi-head attention as torch.nn.MultiheadAttention (batch of independent samples, no masks,
// no dropout): packed in-projection q|k|v, per-head softmax(q k^T / sqrt(d_h)) v, out-projection.
// Self-attention projects q, k, v in one GEMM; cross-attention projects q from the queries and
// k|v from the memory. The softmax weights stay in the cache: the backward needs them and
// callers read them out (attention_mean_over_heads). The forward can be shared by a team of
// threads (slices.h): a self-attention syncs once (every query needs every key), then each thread
// attends with its own query rows over every head; a projected cross-attention shares the heads
// and syncs twice.
//
// Cross-attention of few queries on a long memory (the decoder's N_A motors on the encoder's N_S
// sensors) is cheaper with the k and v projections folded onto the query side. For head h, with
// Wk_h, Wv_h its [dh, d] rows of the in-projection and bk_h, bv_h their biases:
//   scores_h = q_h (mem Wk_h^T + bk_h)^T = (q_h Wk_h) mem^T + (q_h . bk_h) per row, and softmax
//   ignores a constant added along a row, so p_h = softmax(a_h mem^T / sqrt(dh)), a_h = q_h Wk_h;
//   ctx_h = p_h (mem Wv_h^T + bv_h) = (p_h mem) Wv_h^T + bv_h, as each row of p_h sums to one.
// Per sample that is 4 d (Nq d + H Nq Nk) flops against 4 d (Nk d + Nq Nk) for projecting the
// memory (Nq = 6, Nk = 133, d = 128: 7.6x fewer), and every step is row-wise in the queries, so a
// team needs no sync. bk_h's gradient is zero (PyTorch's is rounding error).
#pragma once
#include <omp.h>

#include <cmath>
#include <vector>

#include "policy/exec/slices.h"
#include "policy/kernels/softmax.h"
#include "policy/kernels/tensor.h"
#include "policy/nn/linear.h"
#include "policy/nn/params.h"

namespace anymorph::policy {

// How a cross-attention computes (the choice changes rounding only).
enum class CrossAttention {
  cheaper,         // whichever of the two takes fewer flops for the shapes (fold_is_cheaper)
  project_memory,  // as PyTorch: k|v = mem W_kv^T + b_kv
  fold             // k and v folded onto the queries (above)
};

// Whether folding k and v onto the queries takes fewer flops than projecting the memory.
inline bool fold_is_cheaper(int d, int H, int Nq, int Nk) {
  return static_cast<long>(Nq) * (d + static_cast<long>(H - 1) * Nk) < static_cast<long>(Nk) * d;
}

// A cross-attention's memory packed once for every layer and pass that reads it (float): per
// sample, mem^T as the folded scores' a mem^T takes it, and with bf16 products mem as p mem takes
// it (float reads mem in place). A product on a panel gives the same bits as on mem itself.
struct MemoryPanels {
  std::vector<PackedB> keys, values;  // [B]; values empty when mem is read in place
};

// Sizes m for B samples (before a team shares the packing: the vectors do not move after).
inline void memory_panels_size(MemoryPanels& m, MatmulPrecision mm, int B) {
  m.keys.resize(B);
  m.values.resize(bf16_products(mm) ? B : 0);
}

// Packs mem [B*Nk, d]: this thread's share of the tasks (sample b's keys, sample b's values).
inline void pack_memory_panels(MemoryPanels& m, MatmulPrecision mm, const float* mem, int Nk, int d,
                               const Team& team) {
  const int B = static_cast<int>(m.keys.size()), per = m.values.empty() ? 1 : 2;
  for (int task = team.t; task < B * per; task += team.nt) {
    const int b = task / per;
    const float* M = mem + static_cast<std::size_t>(b) * Nk * d;  // [Nk, d]
    if (task % per == 0)
      pack_b(mm, m.keys[b], d, Nk, M, 1, d);  // mem^T [d, Nk]
    else
      pack_b(mm, m.values[b], Nk, d, M, d, 1);
  }
}

namespace detail {
// C [M, N] = alpha A B (A with strides a_rs, 1) where B is a sample's memory panel when there is
// one, else the strided view (B, b_rs, b_cs).
template <class T>
void gemm_memory(Matmul mm, int M, int N, int K, T alpha, const T* A, long a_rs,
                 const PackedB* panel, const T* B, long b_rs, long b_cs, T* C, long ldc) {
  if constexpr (std::is_same_v<T, float>) {
    if (panel) {
      gemm_f32_packed(M, alpha, A, a_rs, 1, *panel, false, nullptr, C, ldc);
      return;
    }
  }
  gemm<T>(mm.precision, M, N, K, alpha, A, a_rs, 1, B, b_rs, b_cs, false, nullptr, C, ldc);
}
inline const PackedB* panel_of(const MemoryPanels* m, bool values, std::size_t b) {
  if (!m) return nullptr;
  const std::vector<PackedB>& v = values ? m->values : m->keys;
  return b < v.size() ? &v[b] : nullptr;
}
}  // namespace detail

template <class T>
struct AttentionCache {
  Buffer<T> q;    // self: q|k|v [B*Nq, 3d]; cross: q [B*Nq, d]
  Buffer<T> kv;   // cross, projected: k|v [B*Nk, 2d]; folded: a_h = q_h Wk_h per head [B*Nq, H*d]
  Buffer<T> u;    // cross, folded: p_h mem per head [B*Nq, H*d]
  Buffer<T> p;    // softmax weights [B, H, Nq, Nk]; folded: [B, Nq, H, Nk]
  Buffer<T> ctx;  // heads concatenated [B*Nq, d], the out-projection's input
  int B = 0, Nq = 0, Nk = 0;
  bool self = true, folded = false;
};

// Backward scratch, shared by all attention layers of a model.
template <class T>
struct AttentionScratch {
  Buffer<T> dctx;  // [B*Nq, d]
  Buffer<T> dq;    // [B*Nq, 3d] (self) or [B*Nq, d] (cross)
  Buffer<T> dkv;   // [B*Nk, 2d]; folded: d/du, then d/da [B*Nq, H*d]
  Buffer<T> ds;    // [Nq, Nk] per thread
};

namespace detail {
template <class V>
void zero_resize(V& v, std::size_t n) {
  v.resize(n);
  std::fill(v.begin(), v.end(), typename V::value_type(0));
}
// g [R, C] = d/dscores in place, given g = d/dp and the softmax rows p [R, C], times scale (the
// scores' 1/sqrt(dh), folded in).
template <class T>
void softmax_backward_rows(T* g, const T* p, int R, int C, T scale) {
  for (int i = 0; i < R; ++i) {
    Eigen::Map<Eigen::Array<T, 1, Eigen::Dynamic>> gi(g + static_cast<std::size_t>(i) * C, C);
    Eigen::Map<const Eigen::Array<T, 1, Eigen::Dynamic>> pi(p + static_cast<std::size_t>(i) * C, C);
    const T dot = (gi * pi).sum();
    gi = pi * (gi - dot) * scale;
  }
}
}  // namespace detail

namespace detail {
// Rows of a matrix in a larger buffer: row i starts at data + i * ld.
template <class T>
struct Rows {
  T* data;
  long ld;
};
// One head for n query rows: s [n, Nk] = softmax(q [n, dh] k^T * scale), ctx [n, dh] = s v, for
// k, v [Nk, dh].
template <class T>
void attend(Matmul mm, Rows<T> ctx, T* s, Rows<const T> q, Rows<const T> k, Rows<const T> v, int n,
            int Nk, int dh) {
  const T scale = T(1) / std::sqrt(static_cast<T>(dh));
  gemm<T>(mm.precision, n, Nk, dh, scale, q.data, q.ld, 1, k.data, 1, k.ld, false, nullptr, s,
          Nk);  // q k^T
  softmax_rows(s, n, Nk);
  gemm<T>(mm.precision, n, dh, Nk, T(1), s, Nk, 1, v.data, v.ld, 1, false, nullptr, ctx.data,
          ctx.ld);  // p v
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
  const int d = H * dh, bh0 = team.lo(B * H), bh1 = team.hi(B * H);
  parallel_for(bh1 - bh0, static_cast<long>(bh1 - bh0) * Nq * Nk * dh > 32768, [&](int i) {
    const int bh = bh0 + i;
    const int b = bh / H, h = bh % H;
    const T* q = Q + static_cast<std::size_t>(b) * Nq * ldq + h * dh;  // [Nq, dh]
    const T* k = K + static_cast<std::size_t>(b) * Nk * ldk + h * dh;  // [Nk, dh]
    const T* v = V + static_cast<std::size_t>(b) * Nk * ldv + h * dh;  // [Nk, dh]
    T* s = p + static_cast<std::size_t>(bh) * Nq * Nk;                 // [Nq, Nk]
    detail::attend<T>(mm, {ctx + static_cast<std::size_t>(b) * Nq * d + h * dh, d}, s, {q, ldq},
                      {k, ldk}, {v, ldv}, Nq, Nk, dh);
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
    // p, stored by the forward and long out of the caches, is read next by columns (p^T dc).
    // Asked for before dc v^T, it arrives while that product runs instead of stalling p^T dc.
    prefetch_to_l2(pm, block);
    gemm<T>(mm.precision, Nq, Nk, dh, T(1), dc, d, 1, v, 1, ldv, false, nullptr, g,
            Nk);  // dc v^T
    if (dV)       // dV += p^T dc
      gemm<T>(mm.precision, Nk, dh, Nq, T(1), pm, 1, Nk, dc, d, 1, accumulate, nullptr,
              dV + static_cast<std::size_t>(b) * Nk * lddv + h * dh, lddv);
    detail::softmax_backward_rows(g, pm, Nq, Nk, scale);
    gemm<T>(mm.precision, Nq, dh, Nk, T(1), g, Nk, 1, k, ldk, 1, accumulate, nullptr,
            dQ + static_cast<std::size_t>(b) * Nq * lddq + h * dh, lddq);  // dQ += g k
    if (dK)                                                                // dK += g^T q
      gemm<T>(mm.precision, Nk, dh, Nq, T(1), g, 1, Nk, q, ldq, 1, accumulate, nullptr,
              dK + static_cast<std::size_t>(b) * Nk * lddk + h * dh, lddk);
  });
}

// Sizes c for B samples of Nq queries attending to Nk keys (self-attention: Nk = Nq).
template <class T>
void mha_size(AttentionCache<T>& c, const AttentionLayout& L, int B, int Nq, int Nk, bool self,
              CrossAttention how = CrossAttention::cheaper) {
  const int d = L.d, H = L.heads;
  c.B = B;
  c.Nq = Nq;
  c.self = self;
  c.Nk = self ? Nq : Nk;
  c.folded = !self && (how == CrossAttention::fold ||
                       (how == CrossAttention::cheaper && fold_is_cheaper(d, H, Nq, Nk)));
  const std::size_t Rq = static_cast<std::size_t>(B) * Nq, Rk = static_cast<std::size_t>(B) * c.Nk;
  c.p.resize(static_cast<std::size_t>(B) * H * Nq * c.Nk);
  c.ctx.resize(Rq * d);
  c.q.resize(Rq * (self ? 3 : 1) * d);
  if (c.folded) {
    c.kv.resize(Rq * H * d);
    c.u.resize(Rq * H * d);
  } else if (!self) {
    c.kv.resize(Rk * 2 * d);
  }
}

namespace detail {
// The folded cross-attention's forward (see the top of this file) on query rows [r0, r0 + n) of
// the B*Nq: out = MHA(xq, mem) for those rows. Each row needs only itself and its sample's memory.
template <class T>
void folded_cross_rows(Matmul mm, T* out, AttentionCache<T>& c, const T* xq, const T* mem,
                       const T* P, const AttentionLayout& L, std::size_t r0, int n,
                       const MemoryPanels* panels) {
  const int d = L.d, H = L.heads, dh = d / H, Hd = H * d, Nq = c.Nq, Nk = c.Nk;
  const T scale = T(1) / std::sqrt(static_cast<T>(dh));
  T* q = c.q.data() + r0 * d;    // [n, d]
  T* a = c.kv.data() + r0 * Hd;  // [n, H*d]
  T* u = c.u.data() + r0 * Hd;   // [n, H*d]
  linear_forward(mm, q, xq + r0 * d, P, L.q(), n);
  for (int h = 0; h < H; ++h)  // a_h [n, d] = q_h [n, dh] Wk_h [dh, d]
    gemm<T>(mm.precision, n, d, dh, T(1), q + h * dh, d, 1, P + L.k_head(h).w, d, 1, false, nullptr,
            a + h * d, Hd);
  // Per sample, rows (query i, head h) of a and u are rows i * H + h of [n, d] blocks, and the
  // weights p [Nq, H, Nk] are laid out to match: one product per sample serves both heads.
  for (std::size_t r = r0, end = r0 + n; r < end;) {
    const std::size_t b = r / Nq, stop = std::min(end, (b + 1) * Nq);
    const int m = static_cast<int>(stop - r) * H;  // rows (query, head)
    const T* M = mem + b * Nk * d;                 // [Nk, d]
    T* pr = c.p.data() + r * H * Nk;               // [m, Nk]
    gemm_memory(mm, m, Nk, d, scale, c.kv.data() + r * Hd, d, panel_of(panels, false, b), M, 1, d,
                pr, Nk);  // a mem^T
    softmax_rows(pr, m, Nk);
    gemm_memory(mm, m, d, Nk, T(1), pr, Nk, panel_of(panels, true, b), M, d, 1, c.u.data() + r * Hd,
                d);  // p mem
    r = stop;
  }
  for (int h = 0; h < H; ++h)  // ctx_h [n, dh] = u_h Wv_h^T + bv_h
    linear_forward(mm, c.ctx.data() + r0 * d + h * dh, d, u + h * d, Hd, P, L.v_head(h), n);
  linear_forward(mm, out + r0 * d, c.ctx.data() + r0 * d, P, L.out(), n);
}

// Whether a pass on one thread goes sample by sample: a sample's q|k|v (133 x 384 floats at the
// paper's size) are then still in L2 when its heads read them, its context when the
// out-projection does, and so on through the layer; a whole batch slice's would go out to
// memory and back between the steps. A sample's rows must make a good product on their own.
// Rows do not depend on their neighbours, so the bits are those of one pass over the batch.
inline bool by_sample(const Team& team, int B, int N) {
  return team.nt == 1 && B > 1 && N >= 64;
}
}  // namespace detail

// Self-attention of sample b alone, on a cache sized by mha_size for the batch: out's rows of b.
template <class T>
void mha_self_sample_forward(Matmul mm, T* out, AttentionCache<T>& c, const T* xq, const T* P,
                             const AttentionLayout& L, int b) {
  const int d = L.d, H = L.heads, dh = d / H, N = c.Nq;
  const std::size_t r = static_cast<std::size_t>(b) * N;
  T* qkv = c.q.data() + r * 3 * d;
  T* ctx = c.ctx.data() + r * d;
  linear_forward(mm, qkv, xq + r * d, P, L.qkv(), N);
  attention_core_forward(mm, ctx, c.p.data() + r * H * N, qkv, 3 * d, qkv + d, 3 * d, qkv + 2 * d,
                         3 * d, 1, N, N, H, dh);
  linear_forward(mm, out + r * d, ctx, P, L.out(), N);
}

// out [B*Nq, d] = MHA(xq [B*Nq, d], xkv [B*Nk, d]) on a cache sized by mha_size (cross-attention:
// xkv is the memory). In a team each thread projects its rows of queries and memory, attends with
// its heads once all keys and values are there, and projects out its rows once all heads are.
// panels (nullable): xkv already packed, which a folded cross-attention reads instead.
template <class T>
void mha_forward_rows(Matmul mm, T* out, AttentionCache<T>& c, const T* xq, const T* xkv,
                      const T* P, const AttentionLayout& L, const Team& team,
                      const MemoryPanels* panels = nullptr) {
  const int d = L.d, H = L.heads, dh = d / H, B = c.B, Nq = c.Nq, Nk = c.Nk;
  if (c.folded) {  // row-wise throughout: no sync
    team.rows(B, Nq, [&](std::size_t r, int n) {
      detail::folded_cross_rows(mm, out, c, xq, xkv, P, L, r, n, panels);
    });
    return;
  }
  if (c.self) {
    team.rows(B, Nq, [&](std::size_t r, int n) {
      linear_forward(mm, c.q.data() + r * 3 * d, xq + r * d, P, L.qkv(), n);
    });
    team.sync();
    const T* qkv = c.q.data();
    if (team.nt > 1) {
      // Each thread attends with its own query rows over every head and projects them out: no
      // second sync, and rows, not heads, are what a team shares (slices.h TeamSplit). Each
      // thread packs every head's keys for itself, which is cheaper than a second sync.
      team.rows(B, Nq, [&](std::size_t r, int n) {
        const std::size_t b = r / Nq, i = r % Nq;
        const T* qb = qkv + b * Nq * 3 * d;
        for (int h = 0; h < H; ++h)
          detail::attend<T>(mm, {c.ctx.data() + r * d + h * dh, d},
                            c.p.data() + ((b * H + h) * Nq + i) * Nk,
                            {qb + i * 3 * d + h * dh, 3 * d}, {qb + d + h * dh, 3 * d},
                            {qb + 2 * d + h * dh, 3 * d}, n, Nk, dh);
        linear_forward(mm, out + r * d, c.ctx.data() + r * d, P, L.out(), n);
      });
      return;
    }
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
                 const AttentionLayout& L, int B, int Nq, int Nk,
                 CrossAttention how = CrossAttention::cheaper) {
  mha_size(c, L, B, Nq, Nk, xkv == nullptr, how);
  mha_forward_rows(mm, out, c, xq, xkv, P, L, Team{});
}

namespace detail {
// The folded cross-attention's backward below its out-projection: given s.dctx, dxq += d/dxq,
// dmem += d/dmem unless null, dP (nullable) +=.
template <class T>
void folded_cross_backward(Matmul mm, T* dxq, T* dmem, T* dP, const AttentionCache<T>& c,
                           const T* xq, const T* mem, const T* P, const AttentionLayout& L,
                           AttentionScratch<T>& s, const MemoryPanels* panels) {
  const int d = L.d, H = L.heads, dh = d / H, Hd = H * d, B = c.B, Nq = c.Nq, Nk = c.Nk;
  const int Rq = B * Nq, m = Nq * H;  // m: a sample's rows (query, head)
  const T scale = T(1) / std::sqrt(static_cast<T>(dh));
  s.dq.resize(static_cast<std::size_t>(Rq) * d);
  s.dkv.resize(static_cast<std::size_t>(Rq) * Hd);
  T* dua = s.dkv.data();  // d/du, then d/da in place
  const T* dctx = s.dctx.data();
  for (int h = 0; h < H; ++h)  // d/du_h = dctx_h Wv_h; dWv_h += dctx_h^T u_h, dbv_h +=
    linear_backward(mm, dua + h * d, Hd, dP, dctx + h * dh, d, c.u.data() + h * d, Hd, P,
                    L.v_head(h), Rq, false);
  const bool worth_it = static_cast<long>(B) * m * Nk * d > 32768,
             shared = shares_loop(B, worth_it);
  const std::size_t block = static_cast<std::size_t>(m) * Nk;
  s.ds.resize(block * (shared ? omp_get_max_threads() : 1));
  parallel_for(B, worth_it, [&](int b) {
    const std::size_t r = static_cast<std::size_t>(b) * Nq;
    const T* M = mem + static_cast<std::size_t>(b) * Nk * d;  // [Nk, d]
    const T* pb = c.p.data() + r * H * Nk;                    // [m, Nk]
    const T* ab = c.kv.data() + r * Hd;                       // [m, d]
    T* db = dua + r * Hd;                                     // [m, d]
    T* g = s.ds.data() + block * (shared ? omp_get_thread_num() : 0);
    gemm_memory(mm, m, Nk, d, T(1), db, d, panel_of(panels, false, b), M, 1, d, g, Nk);  // du mem^T
    T* dM = dmem ? dmem + static_cast<std::size_t>(b) * Nk * d : nullptr;
    if (dM)  // dmem += p^T du
      gemm<T>(mm.precision, Nk, d, m, T(1), pb, 1, Nk, db, d, 1, true, nullptr, dM, d);
    softmax_backward_rows(g, pb, m, Nk, scale);
    gemm_memory(mm, m, d, Nk, T(1), g, Nk, panel_of(panels, true, b), M, d, 1, db,
                d);  // da = g mem
    if (dM)          // dmem += g^T a
      gemm<T>(mm.precision, Nk, d, m, T(1), g, 1, Nk, ab, d, 1, true, nullptr, dM, d);
  });
  T* dq = s.dq.data();
  const T* q = c.q.data();
  for (int h = 0; h < H; ++h) {
    const LinearLayout k = L.k_head(h);
    // dq_h [Rq, dh] = da_h Wk_h^T; dWk_h [dh, d] += q_h^T da_h (bk_h's gradient is zero)
    gemm<T>(mm.precision, Rq, dh, d, T(1), dua + h * d, Hd, 1, P + k.w, 1, d, false, nullptr,
            dq + h * dh, d);
    if (dP)
      gemm<T>(mm.precision, dh, d, Rq, T(1), q + h * dh, 1, d, dua + h * d, Hd, 1, true, nullptr,
              dP + k.w, d);
  }
  linear_backward(mm, dxq, dP, dq, xq, P, L.q(), Rq);
}
}  // namespace detail

namespace detail {
// A self-attention's backward below its out-projection for samples [b0, b0 + nb): given s.dctx
// (their rows), dx += d/dx and dP (nullable) += on those rows (dx, x: the whole batch's).
template <class T>
void self_attention_core_backward(Matmul mm, T* dx, T* dP, const AttentionCache<T>& c, const T* x,
                                  const T* P, const AttentionLayout& L, AttentionScratch<T>& s,
                                  int b0, int nb) {
  const int d = L.d, H = L.heads, dh = d / H, N = c.Nq;
  const std::size_t r = static_cast<std::size_t>(b0) * N, R = static_cast<std::size_t>(nb) * N;
  s.dq.resize(R * 3 * d);
  T* dqkv = s.dq.data();
  const T* qkv = c.q.data() + r * 3 * d;
  attention_core_backward(mm, dqkv, 3 * d, dqkv + d, 3 * d, dqkv + 2 * d, 3 * d, s.ds,
                          s.dctx.data(), c.p.data() + r * H * N, qkv, 3 * d, qkv + d, 3 * d,
                          qkv + 2 * d, 3 * d, nb, N, N, H, dh, false);
  linear_backward(mm, dx + r * d, dP, dqkv, x + r * d, P, L.qkv(), static_cast<int>(R));
}
}  // namespace detail

// dxq [B*Nq, d] += d/dxq. Cross-attention: dxkv [B*Nk, d] += d/dxkv unless dxkv is null (the
// memory's gradient is not wanted). dP (nullable) accumulates the parameter gradients. panels as
// in mha_forward_rows.
template <class T>
void mha_backward(Matmul mm, T* dxq, T* dxkv, T* dP, const T* dout, const AttentionCache<T>& c,
                  const T* xq, const T* xkv, const T* P, const AttentionLayout& L,
                  AttentionScratch<T>& s, const MemoryPanels* panels = nullptr) {
  const int d = L.d, H = L.heads, dh = d / H, B = c.B, Nq = c.Nq, Nk = c.Nk;
  const std::size_t Rq = static_cast<std::size_t>(B) * Nq, Rk = static_cast<std::size_t>(B) * Nk;
  // Fresh scratch is overwritten, not zeroed and accumulated into.
  s.dctx.resize(Rq * d);
  linear_backward(mm, s.dctx.data(), dP, dout, c.ctx.data(), P, L.out(), static_cast<int>(Rq),
                  false);
  if (c.folded) {
    detail::folded_cross_backward(mm, dxq, dxkv, dP, c, xq, xkv, P, L, s, panels);
    return;
  }
  if (c.self) {
    detail::self_attention_core_backward(mm, dxq, dP, c, xq, P, L, s, 0, B);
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
  const std::size_t Nq = c.Nq, Nk = c.Nk;
  for (std::size_t b = 0; b < static_cast<std::size_t>(c.B); ++b)
    for (std::size_t i = 0; i < Nq; ++i) {
      T* o = out + (b * Nq + i) * Nk;
      for (std::size_t k = 0; k < Nk; ++k) o[k] = 0;
      for (int h = 0; h < H; ++h) {  // row (i, h): p [B, H, Nq, Nk], folded p [B, Nq, H, Nk]
        const std::size_t row = c.folded ? (b * Nq + i) * H + h : (b * H + h) * Nq + i;
        const T* ph = c.p.data() + row * Nk;
        for (std::size_t k = 0; k < Nk; ++k) o[k] += ph[k];
      }
      for (std::size_t k = 0; k < Nk; ++k) o[k] /= H;
    }
}

}  // namespace anymorph::policy
