#include "policy/softmax.h"

#include <cmath>

#ifdef __AVX512F__
#include <immintrin.h>
#endif

namespace anymorph::policy {

#ifdef __AVX512F__
namespace {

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

inline __mmask16 tail_mask(int n) {
  return static_cast<__mmask16>((1u << n) - 1u);
}

}  // namespace

void softmax_rows_f32(float* x, int R, int C) {
  const int full = C / 16 * 16;
  const __mmask16 tm = tail_mask(C - full);
  const __m512 neg_inf = _mm512_set1_ps(-INFINITY);
  for (int i = 0; i < R; ++i) {
    float* row = x + static_cast<std::size_t>(i) * C;
    __m512 vmax = neg_inf;
    for (int c = 0; c < full; c += 16) vmax = _mm512_max_ps(vmax, _mm512_loadu_ps(row + c));
    if (tm) vmax = _mm512_max_ps(vmax, _mm512_mask_loadu_ps(neg_inf, tm, row + full));
    const __m512 m = _mm512_set1_ps(_mm512_reduce_max_ps(vmax));
    __m512 vsum = _mm512_setzero_ps();
    for (int c = 0; c < full; c += 16) {
      const __m512 e = exp_nonpositive(_mm512_sub_ps(_mm512_loadu_ps(row + c), m));
      _mm512_storeu_ps(row + c, e);
      vsum = _mm512_add_ps(vsum, e);
    }
    if (tm) {
      const __m512 e = exp_nonpositive(_mm512_sub_ps(_mm512_maskz_loadu_ps(tm, row + full), m));
      _mm512_mask_storeu_ps(row + full, tm, e);
      vsum = _mm512_mask_add_ps(vsum, tm, vsum, e);
    }
    const __m512 inv = _mm512_set1_ps(1.f / _mm512_reduce_add_ps(vsum));
    for (int c = 0; c < full; c += 16)
      _mm512_storeu_ps(row + c, _mm512_mul_ps(_mm512_loadu_ps(row + c), inv));
    if (tm)
      _mm512_mask_storeu_ps(row + full, tm,
                            _mm512_mul_ps(_mm512_maskz_loadu_ps(tm, row + full), inv));
  }
}

#else

void softmax_rows_f32(float* x, int R, int C) {
  softmax_rows_eigen(x, R, C);
}

#endif

}  // namespace anymorph::policy
