#include "policy/kernels/avx512.h"  // first: see there

#include "policy/nn/features.h"

namespace anymorph::policy {

#ifdef __AVX512F__
namespace {

// detail::sin_half_pi on 8 lanes, the same polynomial in the same order.
__m512d sin_half_pi8(__m512d y) {
  const __m512d y2 = _mm512_mul_pd(y, y);
  __m512d p = _mm512_set1_pd(-1.0 / 1307674368000.0);
  p = _mm512_fmadd_pd(p, y2, _mm512_set1_pd(1.0 / 6227020800.0));
  p = _mm512_fmadd_pd(p, y2, _mm512_set1_pd(-1.0 / 39916800.0));
  p = _mm512_fmadd_pd(p, y2, _mm512_set1_pd(1.0 / 362880.0));
  p = _mm512_fmadd_pd(p, y2, _mm512_set1_pd(-1.0 / 5040.0));
  p = _mm512_fmadd_pd(p, y2, _mm512_set1_pd(1.0 / 120.0));
  p = _mm512_fmadd_pd(p, y2, _mm512_set1_pd(-1.0 / 6.0));
  return _mm512_fmadd_pd(_mm512_mul_pd(y, y2), p, y);
}

}  // namespace

bool phi_row_f32(float* o, double x, const double* k, int H) {
  constexpr double kPi = 3.141592653589793, kHalfPi = kPi / 2, kInvTwoPi = 0.5 / kPi;
  const __m512d xv = _mm512_set1_pd(x), pi = _mm512_set1_pd(kPi), half = _mm512_set1_pd(kHalfPi),
                neg_half = _mm512_set1_pd(-kHalfPi), neg_pi = _mm512_set1_pd(-kPi),
                inv = _mm512_set1_pd(kInvTwoPi), two_pi = _mm512_set1_pd(2 * kPi),
                one_half = _mm512_set1_pd(0.5);
  // (cos_0, sin_0, cos_1, sin_1, ...): lane 2j from the cosines' j, 2j + 1 from the sines' j
  const __m512i interleave =
      _mm512_setr_epi32(0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23);
  for (int i = 0; i < H; i += 8) {
    const int n = H - i < 8 ? H - i : 8;
    const __mmask8 m = static_cast<__mmask8>((1u << n) - 1u);
    __m512d z = _mm512_mul_pd(xv, _mm512_maskz_loadu_pd(m, k + i));
    const __m512d t = _mm512_roundscale_pd(_mm512_fmadd_pd(z, inv, one_half),
                                           _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
    z = _mm512_fnmadd_pd(two_pi, t, z);  // [-pi, pi]
    __m512d ys = _mm512_mask_sub_pd(z, _mm512_cmp_pd_mask(z, half, _CMP_GT_OQ), pi, z);
    ys = _mm512_mask_sub_pd(ys, _mm512_cmp_pd_mask(z, neg_half, _CMP_LT_OQ), neg_pi, z);
    const __m512d c = sin_half_pi8(_mm512_sub_pd(half, _mm512_abs_pd(z))), s = sin_half_pi8(ys);
    const __m512 cs = _mm512_permutex2var_ps(_mm512_castps256_ps512(_mm512_cvtpd_ps(c)), interleave,
                                             _mm512_castps256_ps512(_mm512_cvtpd_ps(s)));
    _mm512_mask_storeu_ps(o + 2 * i, static_cast<__mmask16>((1u << (2 * n)) - 1u), cs);
  }
  return true;
}

#else

bool phi_row_f32(float*, double, const double*, int) {
  return false;
}

#endif

}  // namespace anymorph::policy
