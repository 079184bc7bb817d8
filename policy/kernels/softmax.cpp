#include "policy/kernels/avx512.h"  // first: see there

#include "policy/kernels/softmax.h"

#include <cmath>

namespace anymorph::policy {

#ifdef __AVX512F__
namespace {
using simd::tail_mask;

// e^x for x <= 0 (scores minus their row maximum): x = n ln2 + r with |r| <= ln2 / 2, e^r by a
// degree-7 polynomial (Cephes expf's coefficients, about 1 ulp), times 2^n by vscalefps, which
// underflows cleanly to 0 for very negative x.
inline __m512 exp_nonpositive(__m512 x) {
  const __m512 n = _mm512_roundscale_ps(_mm512_mul_ps(x, _mm512_set1_ps(1.44269504088896341f)),
                                        _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  // ln2 in two parts: n times the short first part is exact for any n that occurs here
  __m512 r = _mm512_fnmadd_ps(n, _mm512_set1_ps(0.693359375f), x);
  r = _mm512_fnmadd_ps(n, _mm512_set1_ps(-2.12194440e-4f), r);
  __m512 p = _mm512_set1_ps(1.9875691500e-4f);
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.3981999507e-3f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(8.3334519073e-3f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(4.1665795894e-2f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.6666665459e-1f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(5.0000001201e-1f));
  p = _mm512_fmadd_ps(p, _mm512_mul_ps(r, r), _mm512_add_ps(r, _mm512_set1_ps(1.f)));
  return _mm512_scalef_ps(p, n);
}

// NR rows together: each row alone is a chain of dependent steps (max, its reduction, the exps'
// sum, its reduction, the division), and interleaving independent rows fills that latency (4 rows
// take about a third of the time of one after another at C = 133).
template <int NR>
void softmax_block(float* x, int C) {
  const int full = C / 16 * 16;
  const __mmask16 tm = tail_mask(C - full);
  const __m512 neg_inf = _mm512_set1_ps(-INFINITY);
  float* row[NR];
  __m512 v[NR];
  for (int j = 0; j < NR; ++j) {
    row[j] = x + static_cast<std::size_t>(j) * C;
    v[j] = neg_inf;
  }
  for (int c = 0; c < full; c += 16)
    for (int j = 0; j < NR; ++j) v[j] = _mm512_max_ps(v[j], _mm512_loadu_ps(row[j] + c));
  if (tm)
    for (int j = 0; j < NR; ++j)
      v[j] = _mm512_max_ps(v[j], _mm512_mask_loadu_ps(neg_inf, tm, row[j] + full));
  __m512 m[NR];
  for (int j = 0; j < NR; ++j) {
    m[j] = _mm512_set1_ps(_mm512_reduce_max_ps(v[j]));
    v[j] = _mm512_setzero_ps();
  }
  for (int c = 0; c < full; c += 16)
    for (int j = 0; j < NR; ++j) {
      const __m512 e = exp_nonpositive(_mm512_sub_ps(_mm512_loadu_ps(row[j] + c), m[j]));
      _mm512_storeu_ps(row[j] + c, e);
      v[j] = _mm512_add_ps(v[j], e);
    }
  if (tm)
    for (int j = 0; j < NR; ++j) {
      const __m512 e =
          exp_nonpositive(_mm512_sub_ps(_mm512_maskz_loadu_ps(tm, row[j] + full), m[j]));
      _mm512_mask_storeu_ps(row[j] + full, tm, e);
      v[j] = _mm512_mask_add_ps(v[j], tm, v[j], e);
    }
  for (int j = 0; j < NR; ++j) v[j] = _mm512_set1_ps(1.f / _mm512_reduce_add_ps(v[j]));
  for (int c = 0; c < full; c += 16)
    for (int j = 0; j < NR; ++j)
      _mm512_storeu_ps(row[j] + c, _mm512_mul_ps(_mm512_loadu_ps(row[j] + c), v[j]));
  if (tm)
    for (int j = 0; j < NR; ++j)
      _mm512_mask_storeu_ps(row[j] + full, tm,
                            _mm512_mul_ps(_mm512_maskz_loadu_ps(tm, row[j] + full), v[j]));
}

}  // namespace

void softmax_rows_f32(float* x, int R, int C) {
  constexpr int kRows = 4;
  int i = 0;
  for (; i + kRows <= R; i += kRows) softmax_block<kRows>(x + static_cast<std::size_t>(i) * C, C);
  for (; i < R; ++i) softmax_block<1>(x + static_cast<std::size_t>(i) * C, C);
}

#else

void softmax_rows_f32(float* x, int R, int C) {
  softmax_rows_eigen(x, R, C);
}

#endif

}  // namespace anymorph::policy
