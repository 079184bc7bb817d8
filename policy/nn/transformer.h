// Post-norm Transformer encoder and decoder layers and stacks, as torch.nn.TransformerEncoderLayer
// / TransformerDecoderLayer / nn.Transformer (ReLU, dropout 0, no masks, final LayerNorm after
// each stack). Rows are samples-major: row b*N + n is token n of sample b.
//   encoder layer: x1 = norm1(x + SA(x));          out = norm2(x1 + FF(x1))
//   decoder layer: y1 = norm1(y + SA(y)); y2 = norm2(y1 + CA(y1, mem)); out = norm3(y2 + FF(y2))
// Each forward is a sizing step (*_size: every buffer the pass writes) and the computation
// (*_rows), which a team of threads (slices.h) can share by rows: the stack's only
// synchronisations are the attentions'.
#pragma once
#include <algorithm>
#include <type_traits>
#include <vector>

#include "policy/nn/activation.h"
#include "policy/nn/attention.h"
#include "policy/nn/layernorm.h"
#include "policy/nn/linear.h"
#include "policy/nn/params.h"

namespace anymorph::policy {

template <class T>
struct EncoderLayerCache {
  AttentionCache<T> sa;
  Buffer<T> r1, x1;      // [R, d] norm1 input (residual sum) and output
  Buffer<T> m1, s1;      // [R] norm1 mean, rstd
  Buffer<T> h;           // [R, ff] relu(linear1(x1))
  Buffer<T> r2, m2, s2;  // norm2 input [R, d], mean, rstd [R]
  Buffer<T> out;         // [R, d]
};

template <class T>
struct DecoderLayerCache {
  AttentionCache<T> sa, ca;
  Buffer<T> r1, x1, m1, s1;  // norm1
  Buffer<T> r2, x2, m2, s2;  // norm2
  Buffer<T> h;               // [R, ff]
  Buffer<T> r3, m3, s3;      // norm3
  Buffer<T> out;             // [R, d]
};

// Backward scratch shared by all layers of a model.
template <class T>
struct LayerScratch {
  AttentionScratch<T> attn;
  Buffer<T> dr, dx, dh;  // [R, d], [R, d], [R, ff]
  Buffer<T> g0, g1;      // stack-level ping-pong gradients [R, d]
};

namespace detail {
template <class T>
void add_into(T* y, const T* x, std::size_t n) {
  parallel_for(n, n >= 65536, [&](std::size_t i) { y[i] += x[i]; });
}
// out [R, d] = linear2(relu(linear1(x))), h [R, ff] keeps relu's output.
template <class T>
void feed_forward(Matmul mm, T* out, T* h, const T* x, const T* P, const LinearLayout& l1,
                  const LinearLayout& l2, int R) {
  linear_forward(mm, h, x, P, l1, R);
  relu_forward(h, static_cast<std::size_t>(R) * l1.out);
  linear_forward(mm, out, h, P, l2, R);
}
// out = norm(r + x) on R rows of width L.dim; r is overwritten by the sum (the norm's input).
template <class T>
void add_norm(T* out, T* mean, T* rstd, T* r, const T* x, const T* P, const LayerNormLayout& L,
              int R) {
  layernorm_forward_residual(out, mean, rstd, r, x, P, L, R);
}
// dx += d/dx of FF at x [R, l1.in] given dout, h [R, l1.out] relu's output; dh is scratch. dx may
// be dout: dout is read before dx is written.
template <class T>
void feed_forward_backward(Matmul mm, T* dx, T* dP, const T* dout, const T* h, const T* x,
                           const T* P, const LinearLayout& l1, const LinearLayout& l2, int R,
                           Buffer<T>& dh) {
  const std::size_t nh = static_cast<std::size_t>(R) * l1.out;
  dh.resize(nh);
  linear_backward(mm, dh.data(), dP, dout, h, P, l2, R, false);
  relu_backward(dh.data(), h, nh);
  linear_backward(mm, dx, dP, dh.data(), x, P, l1, R);
}
// A layer's bottom, x -> self-attention -> + x -> norm1, backward on samples [b0, b0 + nb): dx's
// rows of them (+)= d/dx given dn1 = d/d(norm1's output) on those rows (r1, m1, s1, x, dx: the
// whole batch's). d/dr1 is formed straight in dx when dx is not accumulated into (the attention
// reads its dout before it writes dx), else in scratch.
template <class T>
void self_attention_norm_backward(Matmul mm, T* dx, bool dx_accumulate, Buffer<T>& scratch, T* dP,
                                  const T* dn1, const T* r1, const T* m1, const T* s1,
                                  const LayerNormLayout& norm, const AttentionCache<T>& sa,
                                  const T* x, const T* P, const AttentionLayout& L,
                                  AttentionScratch<T>& s, int b0, int nb) {
  const int N = sa.Nq, R = nb * N, d = norm.dim;
  const std::size_t r = static_cast<std::size_t>(b0) * N, o = r * d,
                    n = static_cast<std::size_t>(R) * d;
  T* dr1 = dx + o;
  if (dx_accumulate) {
    scratch.resize(n);
    dr1 = scratch.data();
  }
  layernorm_backward(dr1, dP, dn1, r1 + o, m1 + r, s1 + r, P, norm, R, false);
  if (dx_accumulate) add_into(dx + o, dr1, n);
  s.dctx.resize(n);
  linear_backward(mm, s.dctx.data(), dP, dr1, sa.ctx.data() + o, P, L.out(), R, false);
  self_attention_core_backward(mm, dx, dP, sa, x, P, L, s, b0, nb);
}

// The encoder layer's backward on samples [b0, b0 + nb): dx's rows of them (+)= d/dx given
// dout's; dP (nullable) +=. Scratch holds those rows only.
template <class T>
void encoder_layer_backward_samples(Matmul mm, T* dx, T* dP, const T* dout,
                                    const EncoderLayerCache<T>& c, const T* x, const T* P,
                                    const EncoderLayerLayout& L, LayerScratch<T>& s,
                                    bool dx_accumulate, int b0, int nb) {
  const int N = c.sa.Nq, R = nb * N, d = L.norm1.dim, ff = L.linear1.out;
  const std::size_t r = static_cast<std::size_t>(b0) * N, o = r * d,
                    n = static_cast<std::size_t>(R) * d;
  s.dr.resize(n);
  layernorm_backward(s.dr.data(), dP, dout + o, c.r2.data() + o, c.m2.data() + r, c.s2.data() + r,
                     P, L.norm2, R, false);
  // d/dx1 = the residual's d/dr2 plus the FF's, in place (the FF reads all of dr before it adds)
  feed_forward_backward(mm, s.dr.data(), dP, s.dr.data(), c.h.data() + r * ff, c.x1.data() + o, P,
                        L.linear1, L.linear2, R, s.dh);
  self_attention_norm_backward(mm, dx, dx_accumulate, s.dx, dP, s.dr.data(), c.r1.data(),
                               c.m1.data(), c.s1.data(), L.norm1, c.sa, x, P, L.self_attn, s.attn,
                               b0, nb);
}
}  // namespace detail

template <class T>
void encoder_layer_size(EncoderLayerCache<T>& c, const EncoderLayerLayout& L, int B, int N) {
  const std::size_t R = static_cast<std::size_t>(B) * N, n = R * L.norm1.dim;
  mha_size(c.sa, L.self_attn, B, N, N, true);
  for (Buffer<T>* b : {&c.r1, &c.x1, &c.r2, &c.out}) b->resize(n);
  for (Buffer<T>* b : {&c.m1, &c.s1, &c.m2, &c.s2}) b->resize(R);
  c.h.resize(R * L.linear1.out);
}

// c.out [B*N, d] = layer(x [B*N, d]) on a cache sized by encoder_layer_size; a team syncs in the
// attention only.
template <class T>
void encoder_layer_rows(Matmul mm, EncoderLayerCache<T>& c, const T* x, const T* P,
                        const EncoderLayerLayout& L, const Team& team) {
  const int d = L.norm1.dim, ff = L.linear1.out, B = c.sa.B, N = c.sa.Nq;
  auto above_attention = [&](std::size_t r, int n) {  // rows [r, r + n): norm1, FF, norm2
    const std::size_t o = r * d;
    detail::add_norm(c.x1.data() + o, c.m1.data() + r, c.s1.data() + r, c.r1.data() + o, x + o, P,
                     L.norm1, n);
    detail::feed_forward(mm, c.r2.data() + o, c.h.data() + r * ff, c.x1.data() + o, P, L.linear1,
                         L.linear2, n);
    detail::add_norm(c.out.data() + o, c.m2.data() + r, c.s2.data() + r, c.r2.data() + o,
                     c.x1.data() + o, P, L.norm2, n);
  };
  if (detail::by_sample(team, B, N)) {  // the whole layer, one sample after another
    for (int b = 0; b < B; ++b) {
      mha_self_sample_forward(mm, c.r1.data(), c.sa, x, P, L.self_attn, b);
      above_attention(static_cast<std::size_t>(b) * N, N);
    }
    return;
  }
  mha_forward_rows(mm, c.r1.data(), c.sa, x, static_cast<const T*>(nullptr), P, L.self_attn, team);
  team.rows(B, N, above_attention);
}

// c.out [B*N, d] = layer(x [B*N, d]).
template <class T>
void encoder_layer_forward(Matmul mm, EncoderLayerCache<T>& c, const T* x, const T* P,
                           const EncoderLayerLayout& L, int B, int N) {
  encoder_layer_size(c, L, B, N);
  encoder_layer_rows(mm, c, x, P, L, Team{});
}

// dx [B*N, d] += d/dx given dout [B*N, d]; dP (nullable) accumulates parameter gradients. Sample
// by sample as the forward (detail::by_sample), each sample's weight gradients added in turn.
template <class T>
void encoder_layer_backward(Matmul mm, T* dx, T* dP, const T* dout, const EncoderLayerCache<T>& c,
                            const T* x, const T* P, const EncoderLayerLayout& L, LayerScratch<T>& s,
                            bool dx_accumulate = true) {
  const int B = c.sa.B, N = c.sa.Nq;
  if (!detail::by_sample(Team{}, B, N)) {
    detail::encoder_layer_backward_samples(mm, dx, dP, dout, c, x, P, L, s, dx_accumulate, 0, B);
    return;
  }
  for (int b = 0; b < B; ++b)
    detail::encoder_layer_backward_samples(mm, dx, dP, dout, c, x, P, L, s, dx_accumulate, b, 1);
}

template <class T>
void decoder_layer_size(DecoderLayerCache<T>& c, const DecoderLayerLayout& L, int B, int Na,
                        int Ns) {
  const std::size_t R = static_cast<std::size_t>(B) * Na, n = R * L.norm1.dim;
  mha_size(c.sa, L.self_attn, B, Na, Na, true);
  mha_size(c.ca, L.cross_attn, B, Na, Ns, false);
  for (Buffer<T>* b : {&c.r1, &c.x1, &c.r2, &c.x2, &c.r3, &c.out}) b->resize(n);
  for (Buffer<T>* b : {&c.m1, &c.s1, &c.m2, &c.s2, &c.m3, &c.s3}) b->resize(R);
  c.h.resize(R * L.linear1.out);
}

// c.out [B*Na, d] = layer(y [B*Na, d], mem [B*Ns, d]) on a cache sized by decoder_layer_size; a
// team syncs in the two attentions only.
template <class T>
void decoder_layer_rows(Matmul mm, DecoderLayerCache<T>& c, const T* y, const T* mem, const T* P,
                        const DecoderLayerLayout& L, const Team& team,
                        const MemoryPanels* memory = nullptr) {
  const int d = L.norm1.dim, ff = L.linear1.out, B = c.sa.B, Na = c.sa.Nq;
  mha_forward_rows(mm, c.r1.data(), c.sa, y, static_cast<const T*>(nullptr), P, L.self_attn, team);
  team.rows(B, Na, [&](std::size_t r, int n) {
    const std::size_t o = r * d;
    detail::add_norm(c.x1.data() + o, c.m1.data() + r, c.s1.data() + r, c.r1.data() + o, y + o, P,
                     L.norm1, n);
  });
  mha_forward_rows(mm, c.r2.data(), c.ca, c.x1.data(), mem, P, L.cross_attn, team, memory);
  team.rows(B, Na, [&](std::size_t r, int n) {
    const std::size_t o = r * d;
    detail::add_norm(c.x2.data() + o, c.m2.data() + r, c.s2.data() + r, c.r2.data() + o,
                     c.x1.data() + o, P, L.norm2, n);
    detail::feed_forward(mm, c.r3.data() + o, c.h.data() + r * ff, c.x2.data() + o, P, L.linear1,
                         L.linear2, n);
    detail::add_norm(c.out.data() + o, c.m3.data() + r, c.s3.data() + r, c.r3.data() + o,
                     c.x2.data() + o, P, L.norm3, n);
  });
}

// c.out [B*Na, d] = layer(y [B*Na, d], mem [B*Ns, d]).
template <class T>
void decoder_layer_forward(Matmul mm, DecoderLayerCache<T>& c, const T* y, const T* mem, const T* P,
                           const DecoderLayerLayout& L, int B, int Na, int Ns) {
  decoder_layer_size(c, L, B, Na, Ns);
  decoder_layer_rows(mm, c, y, mem, P, L, Team{});
}

// dy += d/dy; dmem [B*Ns, d] += d/dmem unless null; dP (nullable) accumulates.
template <class T>
void decoder_layer_backward(Matmul mm, T* dy, T* dmem, T* dP, const T* dout,
                            const DecoderLayerCache<T>& c, const T* y, const T* mem, const T* P,
                            const DecoderLayerLayout& L, LayerScratch<T>& s,
                            bool dy_accumulate = true, const MemoryPanels* memory = nullptr) {
  const int R = c.sa.B * c.sa.Nq;
  const std::size_t n = c.r1.size();
  s.dr.resize(n);
  layernorm_backward(s.dr.data(), dP, dout, c.r3.data(), c.m3.data(), c.s3.data(), P, L.norm3, R,
                     false);
  detail::feed_forward_backward(mm, s.dr.data(), dP, s.dr.data(), c.h.data(), c.x2.data(), P,
                                L.linear1, L.linear2, R,
                                s.dh);  // d/dx2, in place as in the encoder
  s.dx.resize(n);
  layernorm_backward(s.dx.data(), dP, s.dr.data(), c.r2.data(), c.m2.data(), c.s2.data(), P,
                     L.norm2, R, false);
  // d/dx1 = d/dr2 plus the cross-attention's d/dx1, in place
  mha_backward(mm, s.dx.data(), dmem, dP, s.dx.data(), c.ca, c.x1.data(), mem, P, L.cross_attn,
               s.attn, memory);
  detail::self_attention_norm_backward(mm, dy, dy_accumulate, s.dr, dP, s.dx.data(), c.r1.data(),
                                       c.m1.data(), c.s1.data(), L.norm1, c.sa, y, P, L.self_attn,
                                       s.attn, 0, c.sa.B);
}

// A stack: layers, then the final LayerNorm (nn.TransformerEncoder/Decoder's `norm`).
template <class T>
struct EncoderCache {
  std::vector<EncoderLayerCache<T>> layers;
  Buffer<T> mean, rstd, out;  // final norm: [R], [R], [R, d]
};
template <class T>
struct DecoderCache {
  std::vector<DecoderLayerCache<T>> layers;
  Buffer<T> mean, rstd, out;
  MemoryPanels memory;  // float, folded cross-attention: the memory packed for all layers
};

namespace detail {
// A stack's final LayerNorm (EncoderCache or DecoderCache): sizing, and its rows of a team.
template <class Cache>
void final_norm_size(Cache& c, std::size_t R, int d) {
  c.mean.resize(R);
  c.rstd.resize(R);
  c.out.resize(R * d);
}
template <class Cache, class T>
void final_norm_rows(Cache& c, const T* in, const T* P, const LayerNormLayout& norm,
                     const Team& team) {
  const auto& a = c.layers[0].sa;
  team.rows(a.B, a.Nq, [&](std::size_t r, int n) {
    layernorm_forward(c.out.data() + r * norm.dim, c.mean.data() + r, c.rstd.data() + r,
                      in + r * norm.dim, P, norm, n);
  });
}
}  // namespace detail

template <class T>
void encoder_size(EncoderCache<T>& c, const std::vector<EncoderLayerLayout>& L, int B, int N) {
  c.layers.resize(L.size());
  for (std::size_t l = 0; l < L.size(); ++l) encoder_layer_size(c.layers[l], L[l], B, N);
  detail::final_norm_size(c, static_cast<std::size_t>(B) * N, L[0].norm1.dim);
}

// The stack on a cache sized by encoder_size (B, N as sized).
template <class T>
void encoder_rows(Matmul mm, EncoderCache<T>& c, const T* x, const T* P,
                  const std::vector<EncoderLayerLayout>& L, const LayerNormLayout& norm,
                  const Team& team) {
  const T* in = x;
  for (std::size_t l = 0; l < L.size(); ++l) {
    encoder_layer_rows(mm, c.layers[l], in, P, L[l], team);
    in = c.layers[l].out.data();
  }
  detail::final_norm_rows(c, in, P, norm, team);
}

// c.out [B*N, d] = norm(layers(x [B*N, d])).
template <class T>
void encoder_forward(Matmul mm, EncoderCache<T>& c, const T* x, const T* P,
                     const std::vector<EncoderLayerLayout>& L, const LayerNormLayout& norm, int B,
                     int N) {
  encoder_size(c, L, B, N);
  encoder_rows(mm, c, x, P, L, norm, Team{});
}

// dx [B*N, d] += d/dx given dout [B*N, d] (the gradient of c.out); = with dx_accumulate false.
template <class T>
void encoder_backward(Matmul mm, T* dx, T* dP, const T* dout, const EncoderCache<T>& c, const T* x,
                      const T* P, const std::vector<EncoderLayerLayout>& L,
                      const LayerNormLayout& norm, LayerScratch<T>& s, bool dx_accumulate = true) {
  const std::size_t n = c.out.size();
  const int R = static_cast<int>(c.mean.size());
  s.g0.resize(n);
  layernorm_backward(s.g0.data(), dP, dout, c.layers.back().out.data(), c.mean.data(),
                     c.rstd.data(), P, norm, R, false);
  for (std::size_t l = L.size(); l-- > 0;) {
    T* target = dx;
    if (l > 0) {
      s.g1.resize(n);  // overwritten by the layer below
      target = s.g1.data();
    }
    const T* in = l > 0 ? c.layers[l - 1].out.data() : x;
    encoder_layer_backward(mm, target, dP, s.g0.data(), c.layers[l], in, P, L[l], s,
                           l == 0 && dx_accumulate);
    if (l > 0) std::swap(s.g0, s.g1);
  }
}

template <class T>
void decoder_size(DecoderCache<T>& c, const std::vector<DecoderLayerLayout>& L, int B, int Na,
                  int Ns, MatmulPrecision mm) {
  c.layers.resize(L.size());
  for (std::size_t l = 0; l < L.size(); ++l) decoder_layer_size(c.layers[l], L[l], B, Na, Ns);
  detail::final_norm_size(c, static_cast<std::size_t>(B) * Na, L[0].norm1.dim);
  const bool pack = std::is_same_v<T, float> && c.layers[0].ca.folded;
  memory_panels_size(c.memory, mm, pack ? B : 0);
}

// The stack on a cache sized by decoder_size. A team must have synced since the memory was
// written: every decoder row reads all of it.
template <class T>
void decoder_rows(Matmul mm, DecoderCache<T>& c, const T* y, const T* mem, const T* P,
                  const std::vector<DecoderLayerLayout>& L, const LayerNormLayout& norm,
                  const Team& team) {
  if constexpr (std::is_same_v<T, float>) {
    if (!c.memory.keys.empty()) {
      pack_memory_panels(c.memory, mm.precision, mem, c.layers[0].ca.Nk, L[0].norm1.dim, team);
      // layer 0's self-attention syncs before its cross-attention reads the panels
    }
  }
  const T* in = y;
  for (std::size_t l = 0; l < L.size(); ++l) {
    decoder_layer_rows(mm, c.layers[l], in, mem, P, L[l], team, &c.memory);
    in = c.layers[l].out.data();
  }
  detail::final_norm_rows(c, in, P, norm, team);
}

template <class T>
void decoder_forward(Matmul mm, DecoderCache<T>& c, const T* y, const T* mem, const T* P,
                     const std::vector<DecoderLayerLayout>& L, const LayerNormLayout& norm, int B,
                     int Na, int Ns) {
  decoder_size(c, L, B, Na, Ns, mm.precision);
  decoder_rows(mm, c, y, mem, P, L, norm, Team{});
}

// dy [B*Na, d] += d/dy; dmem [B*Ns, d] += d/dmem unless null.
template <class T>
void decoder_backward(Matmul mm, T* dy, T* dmem, T* dP, const T* dout, const DecoderCache<T>& c,
                      const T* y, const T* mem, const T* P,
                      const std::vector<DecoderLayerLayout>& L, const LayerNormLayout& norm,
                      LayerScratch<T>& s) {
  const std::size_t n = c.out.size();
  const int R = static_cast<int>(c.mean.size());
  s.g0.resize(n);
  layernorm_backward(s.g0.data(), dP, dout, c.layers.back().out.data(), c.mean.data(),
                     c.rstd.data(), P, norm, R, false);
  for (std::size_t l = L.size(); l-- > 0;) {
    T* target = dy;
    if (l > 0) {
      s.g1.resize(n);  // overwritten by the layer below
      target = s.g1.data();
    }
    const T* in = l > 0 ? c.layers[l - 1].out.data() : y;
    decoder_layer_backward(mm, target, dmem, dP, s.g0.data(), c.layers[l], in, mem, P, L[l], s,
                           l == 0, &c.memory);
    if (l > 0) std::swap(s.g0, s.g1);
  }
}

}  // namespace anymorph::policy
