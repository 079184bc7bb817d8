// Internal to gemm.cpp and gemm_bf16.cpp (AVX-512 builds only): the panel geometry and the
// register-level pieces the float and bfloat16 kernels share.
#pragma once
#ifdef __AVX512F__
#include <immintrin.h>

#include <cstddef>
#include <cstdint>
#include <type_traits>

namespace anymorph::policy::gemm_detail {

constexpr int kNR = 64;   // columns per packed panel of B: 4 zmm registers
constexpr int kKC = 256;  // depth of one packed block of B (256 x 64 floats = 64 KB per panel)
constexpr int kMC = 144;  // rows of A per block, a multiple of every kernel's MR (6, 8, 12, 16)

// Rows per kernel call for a panel NV vectors wide: 24 accumulators (16 when one vector wide)
// keep both FMA pipes busy through the FMA latency.
constexpr int rows_for(int nv) {
  return nv == 4 ? 6 : nv == 3 ? 8 : nv == 2 ? 12 : 16;
}

// f(std::integral_constant<int, R>{}) for a run-time row count m in [1, MR]: the kernel
// instantiated for exactly the rows left.
template <int MR, class F>
inline void with_rows(int m, F&& f) {
  if constexpr (MR > 0) {
    if (m == MR)
      f(std::integral_constant<int, MR>{});
    else
      with_rows<MR - 1>(m, f);
  }
}

// One panel ncols wide (NV = ceil(ncols / 16) vectors, 1..4), rows [0, m) in kernel calls of
// rows_for(NV) rows and one shorter call for the rest: f(NV, R, i) with NV and R as
// std::integral_constant, i the first row of the call.
template <class F>
inline void for_row_blocks(int ncols, int m, F&& f) {
  auto rows = [&](auto nv) {
    constexpr int MR = rows_for(decltype(nv)::value);
    int i = 0;
    for (; i + MR <= m; i += MR) f(nv, std::integral_constant<int, MR>{}, i);
    if (i < m) with_rows<MR - 1>(m - i, [&](auto r) { f(nv, r, i); });
  };
  switch ((ncols + 15) / 16) {
    case 4:
      rows(std::integral_constant<int, 4>{});
      break;
    case 3:
      rows(std::integral_constant<int, 3>{});
      break;
    case 2:
      rows(std::integral_constant<int, 2>{});
      break;
    default:
      rows(std::integral_constant<int, 1>{});
  }
}

// In place: r[j] becomes column j of the 16 x 16 block whose rows were r[0..15] (three shuffle
// stages).
inline void transpose16(__m512 r[16]) {
  __m512 t[16], u[16];
  for (int i = 0; i < 8; ++i) {
    t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
  }
  // u[4g + c], 128-bit lane L: rows 4g..4g+3 of column 4L + c
  for (int g = 0; g < 4; ++g) {
    u[4 * g + 0] = _mm512_shuffle_ps(t[4 * g + 0], t[4 * g + 2], _MM_SHUFFLE(1, 0, 1, 0));
    u[4 * g + 1] = _mm512_shuffle_ps(t[4 * g + 0], t[4 * g + 2], _MM_SHUFFLE(3, 2, 3, 2));
    u[4 * g + 2] = _mm512_shuffle_ps(t[4 * g + 1], t[4 * g + 3], _MM_SHUFFLE(1, 0, 1, 0));
    u[4 * g + 3] = _mm512_shuffle_ps(t[4 * g + 1], t[4 * g + 3], _MM_SHUFFLE(3, 2, 3, 2));
  }
  for (int c = 0; c < 4; ++c) {
    const __m512 x01 = _mm512_shuffle_f32x4(u[c], u[4 + c], _MM_SHUFFLE(1, 0, 1, 0));
    const __m512 x23 = _mm512_shuffle_f32x4(u[8 + c], u[12 + c], _MM_SHUFFLE(1, 0, 1, 0));
    const __m512 y01 = _mm512_shuffle_f32x4(u[c], u[4 + c], _MM_SHUFFLE(3, 2, 3, 2));
    const __m512 y23 = _mm512_shuffle_f32x4(u[8 + c], u[12 + c], _MM_SHUFFLE(3, 2, 3, 2));
    r[0 + c] = _mm512_shuffle_f32x4(x01, x23, _MM_SHUFFLE(2, 0, 2, 0));
    r[4 + c] = _mm512_shuffle_f32x4(x01, x23, _MM_SHUFFLE(3, 1, 3, 1));
    r[8 + c] = _mm512_shuffle_f32x4(y01, y23, _MM_SHUFFLE(2, 0, 2, 0));
    r[12 + c] = _mm512_shuffle_f32x4(y01, y23, _MM_SHUFFLE(3, 1, 3, 1));
  }
}

// Lanes [0, n) of a 16-lane mask (n clamped to [0, 16]).
inline __mmask16 lanes(int n) {
  return n >= 16 ? __mmask16(0xFFFF) : n <= 0 ? __mmask16(0) : __mmask16((1u << n) - 1u);
}

// Requests the lines of C [MR, ncols] that store_block will write, at the start of a kernel call:
// C is mostly a fresh stream of rows too big for the caches, and a store that misses stalls the
// epilogue for a memory round trip; the kernel's loop hides the prefetch.
template <int MR, int NV>
inline void prefetch_block(float* C, long ldc, int ncols) {
  for (int r = 0; r < MR; ++r)
    for (int v = 0; v < NV && 16 * v < ncols; ++v) __builtin_prefetch(C + r * ldc + 16 * v, 1, 3);
}

// The epilogue both kernels share: C [MR, ncols] of one panel = alpha acc (+ bias) (+ C when
// load_c); columns past ncols are not touched.
template <int MR, int NV>
inline void store_block(__m512 (&acc)[MR][NV], float* C, long ldc, int ncols, float alpha,
                        bool load_c, const float* bias) {
  const __m512 al = _mm512_set1_ps(alpha);
  for (int v = 0; v < NV; ++v) {
    const int c0 = 16 * v;
    if (c0 >= ncols) break;
    const __mmask16 m = lanes(ncols - c0);
    const __m512 bv = bias ? _mm512_maskz_loadu_ps(m, bias + c0) : _mm512_setzero_ps();
    for (int r = 0; r < MR; ++r) {
      float* c = C + r * ldc + c0;
      __m512 x = _mm512_fmadd_ps(acc[r][v], al, bv);
      if (load_c) x = _mm512_add_ps(x, _mm512_maskz_loadu_ps(m, c));
      _mm512_mask_storeu_ps(c, m, x);
    }
  }
}

#ifdef __AVX512BF16__
// The columns of panels [p0, p1) of C = alpha A B (+ C) (+ bias) on bfloat16-rounded operands
// (gemm_bf16.cpp); the same contract as gemm.cpp's float gemm_panels.
void gemm_panels_bf16(int M, int N, int K, float alpha, const float* A, long a_rs, long a_cs,
                      const float* B, long b_rs, long b_cs, bool accumulate, const float* bias,
                      float* C, long ldc, int p0, int p1);
// A whole B [K, N] packed at bfloat16 (PackedB::bf16): uint32 pairs, packed_b_bf16_size of them.
std::size_t packed_b_bf16_size(int K, int N);
void pack_b_bf16_blocks(uint32_t* dst, const float* B, long b_rs, long b_cs, int K, int N);
// gemm_panels_bf16 on such a packed B.
void gemm_panels_bf16_packed(int M, int N, int K, float alpha, const float* A, long a_rs, long a_cs,
                             const uint32_t* Bp, bool accumulate, const float* bias, float* C,
                             long ldc, int p0, int p1);
#endif

}  // namespace anymorph::policy::gemm_detail
#endif  // __AVX512F__
