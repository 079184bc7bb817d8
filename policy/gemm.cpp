#include "policy/gemm.h"

#include <algorithm>
#include <cstddef>
#include <vector>

#ifdef __AVX512F__
#include <immintrin.h>
#endif

namespace anymorph::policy {

#ifdef __AVX512F__
namespace {

constexpr int kNR = 64;   // columns per packed panel of B: 4 zmm registers
constexpr int kKC = 256;  // depth of one packed block of B (256 x 64 floats = 64 KB per panel)
constexpr int kMC = 144;  // rows of A per block, a multiple of every kernel's MR (6, 8, 12, 16)

// Rows per kernel call for a panel NV vectors wide: 24 accumulators (16 when one vector wide)
// keep both FMA pipes busy through the FMA latency.
constexpr int rows_for(int nv) {
  return nv == 4 ? 6 : nv == 3 ? 8 : nv == 2 ? 12 : 16;
}

// B [k0, k0 + kc) x [0, N) into panels of 64 columns, each kc rows of 64 contiguous floats,
// zero-padded past N (the kernel then needs no column tail in its loop, only in the stores).
void pack_b(float* dst, const float* B, long b_rs, long b_cs, int k0, int kc, int N) {
  const int panels = (N + kNR - 1) / kNR;
  for (int p = 0; p < panels; ++p) {
    float* d = dst + static_cast<std::size_t>(p) * kc * kNR;
    const int n0 = p * kNR, nw = std::min(kNR, N - n0);
    if (b_cs == 1) {
      for (int k = 0; k < kc; ++k) {
        const float* src = B + (k0 + k) * b_rs + n0;
        float* row = d + k * kNR;
        std::copy(src, src + nw, row);
        std::fill(row + nw, row + kNR, 0.f);
      }
    } else {
      // Transposed operand (x W^T, q k^T): read along k, which is contiguous there.
      for (int n = 0; n < nw; ++n) {
        const float* src = B + (n0 + n) * b_cs + k0 * b_rs;
        for (int k = 0; k < kc; ++k) d[k * kNR + n] = src[k * b_rs];
      }
      for (int k = 0; k < kc; ++k) std::fill(d + k * kNR + nw, d + (k + 1) * kNR, 0.f);
    }
  }
}

// C [MR, ncols] of one panel = alpha A [MR, kc] Bp [kc, 64] (+ bias) (+ C when load_c).
template <int MR, int NV>
void kernel(int kc, const float* A, long a_rs, long a_cs, const float* Bp, float* C, long ldc,
            int ncols, float alpha, bool load_c, const float* bias) {
  __m512 acc[MR][NV];
  for (int r = 0; r < MR; ++r)
    for (int v = 0; v < NV; ++v) acc[r][v] = _mm512_setzero_ps();
  const float* arow[MR];
  for (int r = 0; r < MR; ++r) arow[r] = A + r * a_rs;
  for (int k = 0; k < kc; ++k) {
    __m512 b[NV];
    for (int v = 0; v < NV; ++v) b[v] = _mm512_load_ps(Bp + k * kNR + 16 * v);
    const long ko = k * a_cs;
    for (int r = 0; r < MR; ++r) {
      const __m512 a = _mm512_set1_ps(arow[r][ko]);
      for (int v = 0; v < NV; ++v) acc[r][v] = _mm512_fmadd_ps(a, b[v], acc[r][v]);
    }
  }
  const __m512 al = _mm512_set1_ps(alpha);
  for (int v = 0; v < NV; ++v) {
    const int c0 = 16 * v;
    if (c0 >= ncols) break;
    const __mmask16 m = ncols - c0 >= 16 ? __mmask16(0xFFFF) : __mmask16((1u << (ncols - c0)) - 1u);
    const __m512 bv = bias ? _mm512_maskz_loadu_ps(m, bias + c0) : _mm512_setzero_ps();
    for (int r = 0; r < MR; ++r) {
      float* c = C + r * ldc + c0;
      __m512 x = _mm512_fmadd_ps(acc[r][v], al, bv);
      if (load_c) x = _mm512_add_ps(x, _mm512_maskz_loadu_ps(m, c));
      _mm512_mask_storeu_ps(c, m, x);
    }
  }
}

// kernel<m, NV> for a run-time row count m in [1, MR].
template <int NV, int MR>
void kernel_rows(int m, int kc, const float* A, long a_rs, long a_cs, const float* Bp, float* C,
                 long ldc, int ncols, float alpha, bool load_c, const float* bias) {
  if constexpr (MR > 0) {
    if (m == MR)
      kernel<MR, NV>(kc, A, a_rs, a_cs, Bp, C, ldc, ncols, alpha, load_c, bias);
    else
      kernel_rows<NV, MR - 1>(m, kc, A, a_rs, a_cs, Bp, C, ldc, ncols, alpha, load_c, bias);
  }
}

template <int NV>
void panel_rows(int i0, int i1, int kc, const float* A, long a_rs, long a_cs, const float* Bp,
                float* C, long ldc, int ncols, float alpha, bool load_c, const float* bias) {
  constexpr int MR = rows_for(NV);
  for (int i = i0; i < i1; i += MR) {
    const int m = std::min(MR, i1 - i);
    const float* a = A + i * a_rs;
    float* c = C + i * ldc;
    if (m == MR)
      kernel<MR, NV>(kc, a, a_rs, a_cs, Bp, c, ldc, ncols, alpha, load_c, bias);
    else
      kernel_rows<NV, MR - 1>(m, kc, a, a_rs, a_cs, Bp, c, ldc, ncols, alpha, load_c, bias);
  }
}

}  // namespace

void gemm_f32(int M, int N, int K, float alpha, const float* A, long a_rs, long a_cs,
              const float* B, long b_rs, long b_cs, bool accumulate, const float* bias, float* C,
              long ldc) {
  if (M <= 0 || N <= 0) return;
  if (K <= 0) {
    for (int i = 0; i < M; ++i)
      for (int j = 0; j < N; ++j) {
        float& c = C[i * ldc + j];
        c = (accumulate ? c : 0.f) + (bias ? bias[j] : 0.f);
      }
    return;
  }
  // Per-thread scratch for the packed B, grown once: a cache, not state (results do not depend
  // on what it held before).
  thread_local std::vector<float, Eigen::aligned_allocator<float>> packed;
  const int panels = (N + kNR - 1) / kNR;
  const std::size_t need = static_cast<std::size_t>(panels) * std::min(K, kKC) * kNR;
  if (packed.size() < need) packed.resize(need);
  for (int k0 = 0; k0 < K; k0 += kKC) {
    const int kc = std::min(kKC, K - k0);
    pack_b(packed.data(), B, b_rs, b_cs, k0, kc, N);
    const bool first = k0 == 0;
    const bool load_c = first ? accumulate : true;
    const float* a = A + k0 * a_cs;
    for (int i0 = 0; i0 < M; i0 += kMC) {
      const int i1 = std::min(M, i0 + kMC);
      for (int p = 0; p < panels; ++p) {
        const int n0 = p * kNR, ncols = std::min(kNR, N - n0);
        const float* Bp = packed.data() + static_cast<std::size_t>(p) * kc * kNR;
        const float* bp = first && bias ? bias + n0 : nullptr;
        float* c = C + n0;
        switch ((ncols + 15) / 16) {
          case 4:
            panel_rows<4>(i0, i1, kc, a, a_rs, a_cs, Bp, c, ldc, ncols, alpha, load_c, bp);
            break;
          case 3:
            panel_rows<3>(i0, i1, kc, a, a_rs, a_cs, Bp, c, ldc, ncols, alpha, load_c, bp);
            break;
          case 2:
            panel_rows<2>(i0, i1, kc, a, a_rs, a_cs, Bp, c, ldc, ncols, alpha, load_c, bp);
            break;
          default:
            panel_rows<1>(i0, i1, kc, a, a_rs, a_cs, Bp, c, ldc, ncols, alpha, load_c, bp);
        }
      }
    }
  }
}

#else  // no AVX-512: Eigen's product

void gemm_f32(int M, int N, int K, float alpha, const float* A, long a_rs, long a_cs,
              const float* B, long b_rs, long b_cs, bool accumulate, const float* bias, float* C,
              long ldc) {
  gemm_eigen(M, N, K, alpha, A, a_rs, a_cs, B, b_rs, b_cs, accumulate, bias, C, ldc);
}

#endif

}  // namespace anymorph::policy
