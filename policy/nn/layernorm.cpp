#include "policy/kernels/avx512.h"  // first: see there

#include "policy/nn/layernorm.h"

#include <algorithm>
#include <cstddef>
#include <type_traits>

namespace anymorph::policy {

#ifdef __AVX512F__
namespace {

// NR rows of width C: x += res (when res), mean and 1 / std of x, out = (x - mean) * rstd * g + b.
// Every row takes the same steps whatever NR (a row's bits do not depend on its neighbours).
template <int NR>
void layernorm_block(float* out, float* mean, float* rstd, float* x, const float* res,
                     const float* g, const float* b, int C) {
  const int full = C / 16 * 16;
  const __mmask16 tm = simd::tail_mask(C - full);
  float* xr[NR];
  __m512 sum[NR];
  for (int j = 0; j < NR; ++j) {
    xr[j] = x + static_cast<std::size_t>(j) * C;
    sum[j] = _mm512_setzero_ps();
  }
  auto load_sum = [&](int j, int c, __mmask16 m) {  // x (+= res) over lanes m at column c
    __m512 v = _mm512_maskz_loadu_ps(m, xr[j] + c);
    if (res) {
      v = _mm512_add_ps(v, _mm512_maskz_loadu_ps(m, res + static_cast<std::size_t>(j) * C + c));
      _mm512_mask_storeu_ps(xr[j] + c, m, v);
    }
    return v;
  };
  for (int c = 0; c < full; c += 16)
    for (int j = 0; j < NR; ++j) sum[j] = _mm512_add_ps(sum[j], load_sum(j, c, 0xFFFF));
  if (tm)
    for (int j = 0; j < NR; ++j) sum[j] = _mm512_add_ps(sum[j], load_sum(j, full, tm));
  __m512 m[NR], var[NR];
  for (int j = 0; j < NR; ++j) {
    m[j] = _mm512_set1_ps(_mm512_reduce_add_ps(sum[j]) / static_cast<float>(C));
    var[j] = _mm512_setzero_ps();
  }
  for (int c = 0; c < full; c += 16)
    for (int j = 0; j < NR; ++j) {
      const __m512 d = _mm512_sub_ps(_mm512_loadu_ps(xr[j] + c), m[j]);
      var[j] = _mm512_fmadd_ps(d, d, var[j]);
    }
  if (tm)
    for (int j = 0; j < NR; ++j) {  // masked-off lanes load 0, so d is -m there: mask the add
      const __m512 d = _mm512_sub_ps(_mm512_maskz_loadu_ps(tm, xr[j] + full), m[j]);
      var[j] = _mm512_mask3_fmadd_ps(d, d, var[j], tm);
    }
  __m512 s[NR];
  for (int j = 0; j < NR; ++j) {
    const float v = _mm512_reduce_add_ps(var[j]) / static_cast<float>(C);
    const float r = 1.f / std::sqrt(v + static_cast<float>(kLayerNormEps));
    mean[j] = _mm512_cvtss_f32(m[j]);
    rstd[j] = r;
    s[j] = _mm512_set1_ps(r);
  }
  auto store = [&](int j, int c, __mmask16 k) {
    const __m512 xhat =
        _mm512_mul_ps(_mm512_sub_ps(_mm512_maskz_loadu_ps(k, xr[j] + c), m[j]), s[j]);
    _mm512_mask_storeu_ps(
        out + static_cast<std::size_t>(j) * C + c, k,
        _mm512_fmadd_ps(xhat, _mm512_maskz_loadu_ps(k, g + c), _mm512_maskz_loadu_ps(k, b + c)));
  };
  for (int c = 0; c < full; c += 16)
    for (int j = 0; j < NR; ++j) store(j, c, 0xFFFF);
  if (tm)
    for (int j = 0; j < NR; ++j) store(j, full, tm);
}

// NR rows of the backward: dg += sum dout * xhat and db += sum dout over the rows in order (when
// dg is not null), then dx (+)= (dout g - mean(dout g) - xhat mean(dout g xhat)) rstd. The
// reductions run in vector lanes, NR rows side by side to fill their latency.
template <int NR>
void layernorm_backward_block(float* dx, float* dg, float* db, const float* dy, const float* x,
                              const float* mean, const float* rstd, const float* g, int C,
                              bool accumulate) {
  const int full = C / 16 * 16;
  const __mmask16 tm = simd::tail_mask(C - full);
  __m512 m[NR], s[NR];
  for (int j = 0; j < NR; ++j) {
    m[j] = _mm512_set1_ps(mean[j]);
    s[j] = _mm512_set1_ps(rstd[j]);
  }
  auto at = [C](const float* a, int j, int c) { return a + static_cast<std::size_t>(j) * C + c; };
  auto xhat = [&](int j, int c, __mmask16 k) {
    return _mm512_mul_ps(_mm512_sub_ps(_mm512_maskz_loadu_ps(k, at(x, j, c)), m[j]), s[j]);
  };
  if (dg) {
    auto sums = [&](int c, __mmask16 k) {
      __m512 ag = _mm512_maskz_loadu_ps(k, dg + c), ab = _mm512_maskz_loadu_ps(k, db + c);
      for (int j = 0; j < NR; ++j) {  // rows in order
        const __m512 d = _mm512_maskz_loadu_ps(k, at(dy, j, c));
        ag = _mm512_fmadd_ps(d, xhat(j, c, k), ag);
        ab = _mm512_add_ps(ab, d);
      }
      _mm512_mask_storeu_ps(dg + c, k, ag);
      _mm512_mask_storeu_ps(db + c, k, ab);
    };
    for (int c = 0; c < full; c += 16) sums(c, 0xFFFF);
    if (tm) sums(full, tm);
  }
  if (!dx) return;
  __m512 sum_dn[NR], sum_dnx[NR];
  for (int j = 0; j < NR; ++j) sum_dn[j] = sum_dnx[j] = _mm512_setzero_ps();
  auto reduce = [&](int c, __mmask16 k) {  // masked-off lanes give dn = 0: they add nothing
    const __m512 gv = _mm512_maskz_loadu_ps(k, g + c);
    for (int j = 0; j < NR; ++j) {
      const __m512 dn = _mm512_mul_ps(_mm512_maskz_loadu_ps(k, at(dy, j, c)), gv);
      sum_dn[j] = _mm512_add_ps(sum_dn[j], dn);
      sum_dnx[j] = _mm512_fmadd_ps(dn, xhat(j, c, k), sum_dnx[j]);
    }
  };
  for (int c = 0; c < full; c += 16) reduce(c, 0xFFFF);
  if (tm) reduce(full, tm);
  __m512 dmean[NR], dnorm_mean[NR];
  for (int j = 0; j < NR; ++j) {
    dmean[j] = _mm512_set1_ps(_mm512_reduce_add_ps(sum_dn[j]) / static_cast<float>(C));
    dnorm_mean[j] = _mm512_set1_ps(_mm512_reduce_add_ps(sum_dnx[j]) / static_cast<float>(C));
  }
  auto write = [&](int c, __mmask16 k) {
    const __m512 gv = _mm512_maskz_loadu_ps(k, g + c);
    for (int j = 0; j < NR; ++j) {
      const __m512 dn = _mm512_mul_ps(_mm512_maskz_loadu_ps(k, at(dy, j, c)), gv);
      __m512 v =
          _mm512_sub_ps(_mm512_sub_ps(dn, dmean[j]), _mm512_mul_ps(xhat(j, c, k), dnorm_mean[j]));
      v = _mm512_mul_ps(v, s[j]);
      float* o = dx + static_cast<std::size_t>(j) * C + c;
      if (accumulate) v = _mm512_add_ps(v, _mm512_maskz_loadu_ps(k, o));
      _mm512_mask_storeu_ps(o, k, v);
    }
  };
  for (int c = 0; c < full; c += 16) write(c, 0xFFFF);
  if (tm) write(full, tm);
}

// Requests rows [r0, min(r1, R)) of a [R, C] array (for writing when Write). What a layer norm
// reads and writes is mostly cold: its output and the stored input its backward reads are
// activations last touched a whole pass earlier, and the loads and stores of a block of 4 rows
// waited on memory (in a 1-thread forward at batch 100 the norms took 6.4-6.8% of the samples,
// 4.4-4.5% with these requests; the backward's 3.1%, 2.4%). kAhead rows ahead is two blocks.
constexpr int kAhead = 8;
template <bool Write>
inline void prefetch_rows(const float* p, int r0, int r1, int R, int C) {
  for (int r = r0; r < std::min(r1, R); ++r)
    for (int c = 0; c < C; c += 16)
      __builtin_prefetch(p + static_cast<std::size_t>(r) * C + c, Write ? 1 : 0, 3);
}

// f(NR, r0) over rows [0, R): blocks of 4 rows (NR a std::integral_constant), then the last
// R % 4 rows one at a time; the blocks shared among the threads when parallel and worth it.
template <class F>
void row_blocks(int R, int C, bool parallel, F&& f) {
  constexpr int kRows = 4;
  const int blocks = (R + kRows - 1) / kRows;
  auto block = [&](int blk) {
    const int r0 = blk * kRows;
    if (r0 + kRows <= R) {
      f(std::integral_constant<int, kRows>{}, r0);
      return;
    }
    for (int r = r0; r < R; ++r) f(std::integral_constant<int, 1>{}, r);
  };
  if (parallel) {
    parallel_for(blocks, static_cast<long>(R) * C >= 65536, block);
  } else {
    for (int blk = 0; blk < blocks; ++blk) block(blk);
  }
}

}  // namespace

bool layernorm_backward_f32(float* dx, float* dg, float* db, const float* dout, const float* x,
                            const float* mean, const float* rstd, const float* g, int R, int C,
                            bool accumulate) {
  // The parameter sums run over the rows in order, on one thread: the result does not depend on
  // the thread count. (The model's backward already runs one batch slice per thread.)
  prefetch_rows<false>(x, 0, kAhead, R, C);
  row_blocks(R, C, !dg, [&](auto nr, int r0) {
    const std::size_t o = static_cast<std::size_t>(r0) * C;
    prefetch_rows<false>(x, r0 + kAhead, r0 + kAhead + decltype(nr)::value, R, C);
    layernorm_backward_block<decltype(nr)::value>(dx ? dx + o : nullptr, dg, db, dout + o, x + o,
                                                  mean + r0, rstd + r0, g, C, accumulate);
  });
  return true;
}

bool layernorm_forward_f32(float* out, float* mean, float* rstd, float* x, const float* res,
                           const float* g, const float* b, int R, int C) {
  auto ahead = [&](int r0, int r1) {
    prefetch_rows<true>(out, r0, r1, R, C);
    if (res) {  // x += res in place
      prefetch_rows<true>(x, r0, r1, R, C);
      prefetch_rows<false>(res, r0, r1, R, C);
    } else {
      prefetch_rows<false>(x, r0, r1, R, C);
    }
  };
  ahead(0, kAhead);
  row_blocks(R, C, true, [&](auto nr, int r0) {
    const std::size_t o = static_cast<std::size_t>(r0) * C;
    ahead(r0 + kAhead, r0 + kAhead + decltype(nr)::value);
    layernorm_block<decltype(nr)::value>(out + o, mean + r0, rstd + r0, x + o,
                                         res ? res + o : nullptr, g, b, C);
  });
  return true;
}

#else

bool layernorm_forward_f32(float*, float*, float*, float*, const float*, const float*, const float*,
                           int, int) {
  return false;
}

bool layernorm_backward_f32(float*, float*, float*, const float*, const float*, const float*,
                            const float*, const float*, int, int, bool) {
  return false;
}

#endif

}  // namespace anymorph::policy
