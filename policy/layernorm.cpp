#include "policy/avx512.h"  // first: see there

#include "policy/layernorm.h"

#include <cstddef>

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

}  // namespace

bool layernorm_forward_f32(float* out, float* mean, float* rstd, float* x, const float* res,
                           const float* g, const float* b, int R, int C) {
  constexpr int kRows = 4;
  const int blocks = (R + kRows - 1) / kRows;
  parallel_for(blocks, static_cast<long>(R) * C >= 65536, [&](int blk) {
    const int r0 = blk * kRows;
    const std::size_t o = static_cast<std::size_t>(r0) * C;
    const float* rs = res ? res + o : nullptr;
    if (r0 + kRows <= R) {
      layernorm_block<kRows>(out + o, mean + r0, rstd + r0, x + o, rs, g, b, C);
      return;
    }
    for (int r = r0; r < R; ++r) {
      const std::size_t ro = static_cast<std::size_t>(r) * C;
      layernorm_block<1>(out + ro, mean + r, rstd + r, x + ro, res ? res + ro : nullptr, g, b, C);
    }
  });
  return true;
}

#else

bool layernorm_forward_f32(float*, float*, float*, float*, const float*, const float*, const float*,
                           int, int) {
  return false;
}

#endif

}  // namespace anymorph::policy
