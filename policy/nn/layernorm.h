// LayerNorm over the last dimension (torch.nn.LayerNorm, eps 1e-5, biased variance).
#pragma once
#include <cmath>
#include <type_traits>

#include "policy/kernels/tensor.h"
#include "policy/nn/params.h"

namespace anymorph::policy {

inline constexpr double kLayerNormEps = 1e-5;

// Float, where compiled for AVX-512 (layernorm.cpp): x [R, C] += res when res is not null (the
// residual sum, kept as the norm's input), then out = norm(x). Rows go 4 at a time: one row's
// mean and variance are two chains of dependent adds, and independent rows fill their latency.
// Returns false (nothing done) without AVX-512.
bool layernorm_forward_f32(float* out, float* mean, float* rstd, float* x, const float* res,
                           const float* g, const float* b, int R, int C);

// The backward below in float on AVX-512 (layernorm.cpp), 4 rows at a time; dg and db (both null,
// or both not) summed over the rows in order. Returns false (nothing done) without AVX-512.
bool layernorm_backward_f32(float* dx, float* dg, float* db, const float* dout, const float* x,
                            const float* mean, const float* rstd, const float* g, int R, int C,
                            bool accumulate);

// out [R, C] = (x - mean) * rstd * g + b; keeps mean [R], rstd [R] for the backward.
template <class T>
void layernorm_forward(T* out, T* mean, T* rstd, const T* x, const T* P, const LayerNormLayout& L,
                       int R) {
  const int C = L.dim;
  const T* g = P + L.g;
  const T* bb = P + L.b;
  if constexpr (std::is_same_v<T, float>) {
    // x is only read when no residual is given
    if (layernorm_forward_f32(out, mean, rstd, const_cast<float*>(x), nullptr, g, bb, R, C)) return;
  }
  parallel_for(R, static_cast<long>(R) * C >= 65536, [&](int r) {
    const T* xr = x + static_cast<std::size_t>(r) * C;
    T* yr = out + static_cast<std::size_t>(r) * C;
    // simd reductions: sums in vector lanes (a fixed order, so still deterministic), which
    // plain loops cannot vectorise without reassociating.
    T m = 0;
#pragma omp simd reduction(+ : m)
    for (int c = 0; c < C; ++c) m += xr[c];
    m /= C;
    T v = 0;
#pragma omp simd reduction(+ : v)
    for (int c = 0; c < C; ++c) v += (xr[c] - m) * (xr[c] - m);
    const T s = T(1) / std::sqrt(v / C + T(kLayerNormEps));
    for (int c = 0; c < C; ++c) yr[c] = (xr[c] - m) * s * g[c] + bb[c];
    mean[r] = m;
    rstd[r] = s;
  });
}

// x [R, C] += res (the residual sum, kept as the norm's input), then out = norm(x).
template <class T>
void layernorm_forward_residual(T* out, T* mean, T* rstd, T* x, const T* res, const T* P,
                                const LayerNormLayout& L, int R) {
  if constexpr (std::is_same_v<T, float>) {
    if (layernorm_forward_f32(out, mean, rstd, x, res, P + L.g, P + L.b, R, L.dim)) return;
  }
  const std::size_t n = static_cast<std::size_t>(R) * L.dim;
  parallel_for(n, n >= 65536, [&](std::size_t i) { x[i] += res[i]; });
  layernorm_forward(out, mean, rstd, x, P, L, R);
}

// dx [R, C] += d/dx (= with accumulate false); when dP is not null, dg += sum_r dout * xhat,
// db += sum_r dout.
template <class T>
void layernorm_backward(T* dx, T* dP, const T* dout, const T* x, const T* mean, const T* rstd,
                        const T* P, const LayerNormLayout& L, int R, bool accumulate = true) {
  const int C = L.dim;
  const T* g = P + L.g;
  T* dg = dP ? dP + L.g : nullptr;
  T* db = dP ? dP + L.b : nullptr;
  if constexpr (std::is_same_v<T, float>) {
    if (layernorm_backward_f32(dx, dg, db, dout, x, mean, rstd, g, R, C, accumulate)) return;
  }
  // Row r's dx and, with sums, its terms of dg and db: one pass over dout and x (they come from
  // memory: a slice's rows outgrow the caches).
  auto row = [&](int r, bool sums) {
    const T* xr = x + static_cast<std::size_t>(r) * C;
    const T* dyr = dout + static_cast<std::size_t>(r) * C;
    const T m = mean[r], s = rstd[r];
    if (sums) {
#pragma omp simd
      for (int c = 0; c < C; ++c) {
        dg[c] += dyr[c] * (xr[c] - m) * s;
        db[c] += dyr[c];
      }
    }
    if (!dx) return;
    T* dxr = dx + static_cast<std::size_t>(r) * C;
    T dmean = 0, dnorm_mean = 0;
#pragma omp simd reduction(+ : dmean, dnorm_mean)
    for (int c = 0; c < C; ++c) {
      const T dn = dyr[c] * g[c];
      dmean += dn;
      dnorm_mean += dn * (xr[c] - m) * s;
    }
    dmean /= C;
    dnorm_mean /= C;
    if (accumulate)
      for (int c = 0; c < C; ++c)
        dxr[c] += (dyr[c] * g[c] - dmean - (xr[c] - m) * s * dnorm_mean) * s;
    else
      for (int c = 0; c < C; ++c)
        dxr[c] = (dyr[c] * g[c] - dmean - (xr[c] - m) * s * dnorm_mean) * s;
  };
  if (dP) {
    // The parameter sums run over the rows in order, on one thread: the result does not depend
    // on the thread count. (The model's backward already runs one batch slice per thread.)
    for (int r = 0; r < R; ++r) row(r, true);
    return;
  }
  parallel_for(R, static_cast<long>(R) * C >= 65536, [&](int r) { row(r, false); });
}

}  // namespace anymorph::policy
