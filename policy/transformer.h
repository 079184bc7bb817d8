// Post-norm Transformer encoder and decoder layers and stacks, as torch.nn.TransformerEncoderLayer
// / TransformerDecoderLayer / nn.Transformer (ReLU, dropout 0, no masks, final LayerNorm after
// each stack). Rows are samples-major: row b*N + n is token n of sample b.
//   encoder layer: x1 = norm1(x + SA(x));          out = norm2(x1 + FF(x1))
//   decoder layer: y1 = norm1(y + SA(y)); y2 = norm2(y1 + CA(y1, mem)); out = norm3(y2 + FF(y2))
#pragma once
#include <algorithm>
#include <vector>

#include "policy/activation.h"
#include "policy/attention.h"
#include "policy/layernorm.h"
#include "policy/linear.h"
#include "policy/params.h"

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
#pragma omp parallel for schedule(static) if (n >= 65536)
  for (std::size_t i = 0; i < n; ++i) y[i] += x[i];
}
template <class T>
void feed_forward(Matmul mm, T* out, Buffer<T>& h, const T* x, const T* P,
                  const LinearLayout& l1, const LinearLayout& l2, int R) {
  h.resize(static_cast<std::size_t>(R) * l1.out);
  linear_forward(mm, h.data(), x, P, l1, R);
  relu_forward(h.data(), h.size());
  linear_forward(mm, out, h.data(), P, l2, R);
}
// dx += d/dx of FF at x given dout; dh is scratch.
template <class T>
void feed_forward_backward(Matmul mm, T* dx, T* dP, const T* dout, const Buffer<T>& h,
                           const T* x, const T* P, const LinearLayout& l1, const LinearLayout& l2,
                           int R, Buffer<T>& dh) {
  dh.resize(h.size());
  linear_backward(mm, dh.data(), dP, dout, h.data(), P, l2, R, false);
  relu_backward(dh.data(), h.data(), h.size());
  linear_backward(mm, dx, dP, dh.data(), x, P, l1, R);
}
template <class T>
void norm_forward(Buffer<T>& out, Buffer<T>& m, Buffer<T>& s, const T* x, const T* P,
                  const LayerNormLayout& L, int R) {
  out.resize(static_cast<std::size_t>(R) * L.dim);
  m.resize(R);
  s.resize(R);
  layernorm_forward(out.data(), m.data(), s.data(), x, P, L, R);
}
}  // namespace detail

// c.out [B*N, d] = layer(x [B*N, d]).
template <class T>
void encoder_layer_forward(Matmul mm, EncoderLayerCache<T>& c, const T* x, const T* P,
                           const EncoderLayerLayout& L, int B, int N) {
  const int R = B * N, d = L.norm1.dim;
  const std::size_t n = static_cast<std::size_t>(R) * d;
  c.r1.resize(n);
  mha_forward(mm, c.r1.data(), c.sa, x, static_cast<const T*>(nullptr), P, L.self_attn, B, N, N);
  detail::add_into(c.r1.data(), x, n);
  detail::norm_forward(c.x1, c.m1, c.s1, c.r1.data(), P, L.norm1, R);
  c.r2.resize(n);
  detail::feed_forward(mm, c.r2.data(), c.h, c.x1.data(), P, L.linear1, L.linear2, R);
  detail::add_into(c.r2.data(), c.x1.data(), n);
  detail::norm_forward(c.out, c.m2, c.s2, c.r2.data(), P, L.norm2, R);
}

// dx [B*N, d] += d/dx given dout [B*N, d]; dP (nullable) accumulates parameter gradients.
template <class T>
void encoder_layer_backward(Matmul mm, T* dx, T* dP, const T* dout,
                            const EncoderLayerCache<T>& c, const T* x, const T* P,
                            const EncoderLayerLayout& L, LayerScratch<T>& s,
                            bool dx_accumulate = true) {
  const int R = c.sa.B * c.sa.Nq;
  const std::size_t n = c.r1.size();
  s.dr.resize(n);
  layernorm_backward(s.dr.data(), dP, dout, c.r2.data(), c.m2.data(), c.s2.data(), P, L.norm2, R,
                     false);
  s.dx.assign(s.dr.begin(), s.dr.end());
  detail::feed_forward_backward(mm, s.dx.data(), dP, s.dr.data(), c.h, c.x1.data(), P, L.linear1,
                                L.linear2, R, s.dh);
  s.dr.resize(n);
  layernorm_backward(s.dr.data(), dP, s.dx.data(), c.r1.data(), c.m1.data(), c.s1.data(), P,
                     L.norm1, R, false);
  if (dx_accumulate)
    detail::add_into(dx, s.dr.data(), n);
  else
    std::copy(s.dr.begin(), s.dr.end(), dx);
  mha_backward(mm, dx, static_cast<T*>(nullptr), dP, s.dr.data(), c.sa, x,
               static_cast<const T*>(nullptr), P, L.self_attn, s.attn);
}

// c.out [B*Na, d] = layer(y [B*Na, d], mem [B*Ns, d]).
template <class T>
void decoder_layer_forward(Matmul mm, DecoderLayerCache<T>& c, const T* y, const T* mem,
                           const T* P, const DecoderLayerLayout& L, int B, int Na, int Ns) {
  const int R = B * Na, d = L.norm1.dim;
  const std::size_t n = static_cast<std::size_t>(R) * d;
  c.r1.resize(n);
  mha_forward(mm, c.r1.data(), c.sa, y, static_cast<const T*>(nullptr), P, L.self_attn, B, Na, Na);
  detail::add_into(c.r1.data(), y, n);
  detail::norm_forward(c.x1, c.m1, c.s1, c.r1.data(), P, L.norm1, R);
  c.r2.resize(n);
  mha_forward(mm, c.r2.data(), c.ca, c.x1.data(), mem, P, L.cross_attn, B, Na, Ns);
  detail::add_into(c.r2.data(), c.x1.data(), n);
  detail::norm_forward(c.x2, c.m2, c.s2, c.r2.data(), P, L.norm2, R);
  c.r3.resize(n);
  detail::feed_forward(mm, c.r3.data(), c.h, c.x2.data(), P, L.linear1, L.linear2, R);
  detail::add_into(c.r3.data(), c.x2.data(), n);
  detail::norm_forward(c.out, c.m3, c.s3, c.r3.data(), P, L.norm3, R);
}

// dy += d/dy; dmem [B*Ns, d] += d/dmem unless null; dP (nullable) accumulates.
template <class T>
void decoder_layer_backward(Matmul mm, T* dy, T* dmem, T* dP, const T* dout,
                            const DecoderLayerCache<T>& c, const T* y, const T* mem, const T* P,
                            const DecoderLayerLayout& L, LayerScratch<T>& s,
                            bool dy_accumulate = true) {
  const int R = c.sa.B * c.sa.Nq;
  const std::size_t n = c.r1.size();
  s.dr.resize(n);
  layernorm_backward(s.dr.data(), dP, dout, c.r3.data(), c.m3.data(), c.s3.data(), P, L.norm3, R,
                     false);
  s.dx.assign(s.dr.begin(), s.dr.end());
  detail::feed_forward_backward(mm, s.dx.data(), dP, s.dr.data(), c.h, c.x2.data(), P, L.linear1,
                                L.linear2, R, s.dh);
  s.dr.resize(n);
  layernorm_backward(s.dr.data(), dP, s.dx.data(), c.r2.data(), c.m2.data(), c.s2.data(), P,
                     L.norm2, R, false);
  s.dx.assign(s.dr.begin(), s.dr.end());
  mha_backward(mm, s.dx.data(), dmem, dP, s.dr.data(), c.ca, c.x1.data(), mem, P, L.cross_attn,
               s.attn);
  s.dr.resize(n);
  layernorm_backward(s.dr.data(), dP, s.dx.data(), c.r1.data(), c.m1.data(), c.s1.data(), P,
                     L.norm1, R, false);
  if (dy_accumulate)
    detail::add_into(dy, s.dr.data(), n);
  else
    std::copy(s.dr.begin(), s.dr.end(), dy);
  mha_backward(mm, dy, static_cast<T*>(nullptr), dP, s.dr.data(), c.sa, y,
               static_cast<const T*>(nullptr), P, L.self_attn, s.attn);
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
};

// c.out [B*N, d] = norm(layers(x [B*N, d])).
template <class T>
void encoder_forward(Matmul mm, EncoderCache<T>& c, const T* x, const T* P,
                     const std::vector<EncoderLayerLayout>& L, const LayerNormLayout& norm, int B,
                     int N) {
  c.layers.resize(L.size());
  const T* in = x;
  for (std::size_t l = 0; l < L.size(); ++l) {
    encoder_layer_forward(mm, c.layers[l], in, P, L[l], B, N);
    in = c.layers[l].out.data();
  }
  detail::norm_forward(c.out, c.mean, c.rstd, in, P, norm, B * N);
}

// dx [B*N, d] += d/dx given dout [B*N, d] (the gradient of c.out); = with dx_accumulate false.
template <class T>
void encoder_backward(Matmul mm, T* dx, T* dP, const T* dout, const EncoderCache<T>& c,
                      const T* x, const T* P, const std::vector<EncoderLayerLayout>& L,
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
void decoder_forward(Matmul mm, DecoderCache<T>& c, const T* y, const T* mem, const T* P,
                     const std::vector<DecoderLayerLayout>& L, const LayerNormLayout& norm, int B,
                     int Na, int Ns) {
  c.layers.resize(L.size());
  const T* in = y;
  for (std::size_t l = 0; l < L.size(); ++l) {
    decoder_layer_forward(mm, c.layers[l], in, mem, P, L[l], B, Na, Ns);
    in = c.layers[l].out.data();
  }
  detail::norm_forward(c.out, c.mean, c.rstd, in, P, norm, B * Na);
}

// dy [B*Na, d] += d/dy; dmem [B*Ns, d] += d/dmem unless null.
template <class T>
void decoder_backward(Matmul mm, T* dy, T* dmem, T* dP, const T* dout,
                      const DecoderCache<T>& c, const T* y, const T* mem, const T* P,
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
                           l == 0);
    if (l > 0) std::swap(s.g0, s.g1);
  }
}

}  // namespace anymorph::policy
