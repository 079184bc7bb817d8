#include "policy/gemm.h"

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <omp.h>

#ifdef __AVX512F__
#include <immintrin.h>
#endif

namespace anymorph::policy {

const char* matmul_precision_name(MatmulPrecision p) {
  return p == MatmulPrecision::medium ? "medium" : "highest";
}

MatmulPrecision parse_matmul_precision(std::string_view name) {
  if (name == "highest") return MatmulPrecision::highest;
  if (name == "medium") return MatmulPrecision::medium;
  throw std::invalid_argument("matmul precision '" + std::string(name) +
                              "': expected 'highest' (float products) or 'medium' (bfloat16 "
                              "operands, float accumulation)");
}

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

// B [k0, k0 + kc) x [0, N) into panels of 64 columns, each kc rows of 64 contiguous floats,
// zero-padded past N (the kernel then needs no column tail in its loop, only in the stores).
// Panels [p0, p1) only; dst holds them from its start.
void pack_b(float* dst, const float* B, long b_rs, long b_cs, int k0, int kc, int N, int p0,
            int p1) {
  for (int p = p0; p < p1; ++p) {
    float* d = dst + static_cast<std::size_t>(p - p0) * kc * kNR;
    const int n0 = p * kNR, nw = std::min(kNR, N - n0);
    if (b_cs == 1) {
      for (int k = 0; k < kc; ++k) {
        const float* src = B + (k0 + k) * b_rs + n0;
        float* row = d + k * kNR;
        std::copy(src, src + nw, row);
        std::fill(row + nw, row + kNR, 0.f);
      }
      continue;
    }
    // Transposed operand (x W^T, q k^T): rows of B^T are contiguous along k when b_rs == 1;
    // whole 16 x 16 blocks go through registers, the tails element by element.
    int nb = 0, kb = 0;
    if (b_rs == 1) {
      for (; nb + 16 <= nw; nb += 16) {
        for (kb = 0; kb + 16 <= kc; kb += 16) {
          __m512 r[16];
          for (int i = 0; i < 16; ++i) r[i] = _mm512_loadu_ps(B + (n0 + nb + i) * b_cs + k0 + kb);
          transpose16(r);
          for (int j = 0; j < 16; ++j) _mm512_store_ps(d + (kb + j) * kNR + nb, r[j]);
        }
        for (int n = nb; n < nb + 16; ++n)
          for (int k = kb; k < kc; ++k) d[k * kNR + n] = B[(n0 + n) * b_cs + (k0 + k)];
      }
    }
    for (int n = nb; n < nw; ++n) {
      const float* src = B + (n0 + n) * b_cs + k0 * b_rs;
      for (int k = 0; k < kc; ++k) d[k * kNR + n] = src[k * b_rs];
    }
    for (int k = 0; k < kc; ++k) std::fill(d + k * kNR + nw, d + (k + 1) * kNR, 0.f);
  }
}

// C [MR, ncols] of one panel = alpha A [MR, kc] Bp [kc, 64] (+ bias) (+ C when load_c).
template <int MR, int NV>
void kernel(int kc, const float* A, long a_rs, long a_cs, const float* Bp, long ldbp, float* C,
            long ldc, int ncols, float alpha, bool load_c, const float* bias) {
  __m512 acc[MR][NV];
  for (int r = 0; r < MR; ++r)
    for (int v = 0; v < NV; ++v) acc[r][v] = _mm512_setzero_ps();
  const float* arow[MR];
  for (int r = 0; r < MR; ++r) arow[r] = A + r * a_rs;
  for (int k = 0; k < kc; ++k) {
    __m512 b[NV];
    for (int v = 0; v < NV; ++v) b[v] = _mm512_loadu_ps(Bp + k * ldbp + 16 * v);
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
void kernel_rows(int m, int kc, const float* A, long a_rs, long a_cs, const float* Bp, long ldbp,
                 float* C, long ldc, int ncols, float alpha, bool load_c, const float* bias) {
  if constexpr (MR > 0) {
    if (m == MR)
      kernel<MR, NV>(kc, A, a_rs, a_cs, Bp, ldbp, C, ldc, ncols, alpha, load_c, bias);
    else
      kernel_rows<NV, MR - 1>(m, kc, A, a_rs, a_cs, Bp, ldbp, C, ldc, ncols, alpha, load_c, bias);
  }
}

template <int NV>
void panel_rows(int i0, int i1, int kc, const float* A, long a_rs, long a_cs, const float* Bp,
                long ldbp, float* C, long ldc, int ncols, float alpha, bool load_c,
                const float* bias) {
  constexpr int MR = rows_for(NV);
  for (int i = i0; i < i1; i += MR) {
    const int m = std::min(MR, i1 - i);
    const float* a = A + i * a_rs;
    float* c = C + i * ldc;
    if (m == MR)
      kernel<MR, NV>(kc, a, a_rs, a_cs, Bp, ldbp, c, ldc, ncols, alpha, load_c, bias);
    else
      kernel_rows<NV, MR - 1>(m, kc, a, a_rs, a_cs, Bp, ldbp, c, ldc, ncols, alpha, load_c, bias);
  }
}

// The columns of panels [p0, p1) of C.
void gemm_panels(int M, int N, int K, float alpha, const float* A, long a_rs, long a_cs,
                 const float* B, long b_rs, long b_cs, bool accumulate, const float* bias, float* C,
                 long ldc, int p0, int p1) {
  // Per-thread scratch for the packed B, grown once: a cache, not state (results do not depend
  // on what it held before).
  thread_local std::vector<float, Eigen::aligned_allocator<float>> packed;
  // A row-major B whose columns fill whole vectors is read in place (dy W, dy^T x, p v): the
  // kernel then needs neither padding nor a copy.
  const bool direct = b_cs == 1 && N % 16 == 0;
  const std::size_t need = direct ? 0 : static_cast<std::size_t>(p1 - p0) * std::min(K, kKC) * kNR;
  if (packed.size() < need) packed.resize(need);
  for (int k0 = 0; k0 < K; k0 += kKC) {
    const int kc = std::min(kKC, K - k0);
    if (!direct) pack_b(packed.data(), B, b_rs, b_cs, k0, kc, N, p0, p1);
    const bool first = k0 == 0;
    const bool load_c = first ? accumulate : true;
    const float* a = A + k0 * a_cs;
    for (int i0 = 0; i0 < M; i0 += kMC) {
      const int i1 = std::min(M, i0 + kMC);
      for (int p = p0; p < p1; ++p) {
        const int n0 = p * kNR, ncols = std::min(kNR, N - n0);
        const float* Bp = direct ? B + k0 * b_rs + n0
                                 : packed.data() + static_cast<std::size_t>(p - p0) * kc * kNR;
        const long ldbp = direct ? b_rs : kNR;
        const float* bp = first && bias ? bias + n0 : nullptr;
        float* c = C + n0;
        switch ((ncols + 15) / 16) {
          case 4:
            panel_rows<4>(i0, i1, kc, a, a_rs, a_cs, Bp, ldbp, c, ldc, ncols, alpha, load_c, bp);
            break;
          case 3:
            panel_rows<3>(i0, i1, kc, a, a_rs, a_cs, Bp, ldbp, c, ldc, ncols, alpha, load_c, bp);
            break;
          case 2:
            panel_rows<2>(i0, i1, kc, a, a_rs, a_cs, Bp, ldbp, c, ldc, ncols, alpha, load_c, bp);
            break;
          default:
            panel_rows<1>(i0, i1, kc, a, a_rs, a_cs, Bp, ldbp, c, ldc, ncols, alpha, load_c, bp);
        }
      }
    }
  }
}

#ifdef __AVX512BF16__
// ---- bfloat16 operands, fp32 accumulation (vdpbf16ps) --------------------------------------
// Both operands are rounded to bf16 (nearest even) while packed; each vdpbf16ps lane adds the
// products of one pair of k to its fp32 accumulator. Packed A: rows of kp pairs (uint32 =
// (A(i, 2kk), A(i, 2kk+1))). Packed B: per pair kk, 64 columns of 2 bf16 (uint32 per column).

// One float as bf16 by the same instruction the vector paths use (so every path rounds alike).
inline uint16_t bf16_of(float x) {
  const __m128bh r = _mm_cvtneps_pbh(_mm_set_ss(x));
  return static_cast<uint16_t>(_mm_extract_epi16(reinterpret_cast<__m128i>(r), 0));
}
inline uint32_t bf16_pair(float lo, float hi) {
  return static_cast<uint32_t>(bf16_of(lo)) | (static_cast<uint32_t>(bf16_of(hi)) << 16);
}
// 32 floats (lo: k .. k+15, hi: k+16 .. k+31) as 16 pairs in k order.
inline __m512 pairs_of(__m512 lo, __m512 hi) {
  return reinterpret_cast<__m512>(_mm512_cvtne2ps_pbh(hi, lo));
}

// Lanes [0, n) of a 16-lane mask (n clamped to [0, 16]).
inline __mmask16 lanes(int n) {
  return n >= 16 ? __mmask16(0xFFFF) : n <= 0 ? __mmask16(0) : __mmask16((1u << n) - 1u);
}
// Up to 32 contiguous floats (n of them, the rest zero) as pairs.
inline __m512 pairs_from(const float* src, int n) {
  return pairs_of(_mm512_maskz_loadu_ps(lanes(n), src),
                  _mm512_maskz_loadu_ps(lanes(n - 16), src + 16));
}

// A [i0, i0 + mb) x [k0, k0 + kc) into dst: row r at dst + r * kp (kp = ceil(kc / 2) pairs; an
// odd kc's last pair has a zero partner).
void pack_a_bf16(uint32_t* dst, const float* A, long a_rs, long a_cs, int i0, int mb, int k0,
                 int kc) {
  const int kp = (kc + 1) / 2;
  if (a_cs == 1) {
    for (int r = 0; r < mb; ++r) {
      const float* src = A + (i0 + r) * a_rs + k0;
      float* d = reinterpret_cast<float*>(dst + static_cast<std::size_t>(r) * kp);
      for (int k = 0; k < kc; k += 32)
        _mm512_mask_storeu_ps(d + k / 2, lanes((std::min(32, kc - k) + 1) / 2),
                              pairs_from(src + k, kc - k));
    }
    return;
  }
  if (a_rs == 1) {
    // A^T stored row-major (dy^T x, p^T dc): 16 rows x 32 k through two register transposes.
    for (int rb = 0; rb < mb; rb += 16) {
      const __mmask16 rows = lanes(mb - rb);
      for (int kb = 0; kb < kc; kb += 32) {
        const int nk = std::min(32, kc - kb);
        __m512 lo[16], hi[16];
        for (int t = 0; t < 16; ++t) {
          const float* a = A + (k0 + kb + t) * a_cs + i0 + rb;
          lo[t] = t < nk ? _mm512_maskz_loadu_ps(rows, a) : _mm512_setzero_ps();
          hi[t] = t + 16 < nk ? _mm512_maskz_loadu_ps(rows, a + 16 * a_cs) : _mm512_setzero_ps();
        }
        transpose16(lo);
        transpose16(hi);
        for (int j = 0; j < std::min(16, mb - rb); ++j)
          _mm512_mask_storeu_ps(
              reinterpret_cast<float*>(dst + static_cast<std::size_t>(rb + j) * kp + kb / 2),
              lanes((nk + 1) / 2), pairs_of(lo[j], hi[j]));
      }
    }
    return;
  }
  for (int r = 0; r < mb; ++r)  // general strides: not used by the layers, kept correct
    for (int k = 0; k < kc; k += 2) {
      const float* a = A + (i0 + r) * a_rs;
      dst[static_cast<std::size_t>(r) * kp + k / 2] =
          bf16_pair(a[(k0 + k) * a_cs], k + 1 < kc ? a[(k0 + k + 1) * a_cs] : 0.f);
    }
}

// B [k0, k0 + kc) x panels [p0, p1) into dst: panel p at dst + (p - p0) * kp * 64, pair kk of
// column j at [kk * 64 + j]; zero past N and past kc.
void pack_b_bf16(uint32_t* dst, const float* B, long b_rs, long b_cs, int k0, int kc, int N, int p0,
                 int p1) {
  const int kp = (kc + 1) / 2;
  // (lo, hi) interleaved: 16-bit element 2j is lo[j], 2j + 1 is hi[j]
  const __m512i inter = _mm512_set_epi16(31, 15, 30, 14, 29, 13, 28, 12, 27, 11, 26, 10, 25, 9, 24,
                                         8, 23, 7, 22, 6, 21, 5, 20, 4, 19, 3, 18, 2, 17, 1, 16, 0);
  for (int p = p0; p < p1; ++p) {
    uint32_t* d = dst + static_cast<std::size_t>(p - p0) * kp * kNR;
    const int n0 = p * kNR, nw = std::min(kNR, N - n0);
    if (b_cs == 1) {
      for (int kk = 0; kk < kp; ++kk) {
        const float* r0 = B + (k0 + 2 * kk) * b_rs + n0;
        const bool r1 = 2 * kk + 1 < kc;
        for (int c = 0; c < kNR; c += 16) {
          const __mmask16 m = lanes(nw - c);
          const __m512 lo = _mm512_maskz_loadu_ps(m, r0 + c);
          const __m512 hi = r1 ? _mm512_maskz_loadu_ps(m, r0 + b_rs + c) : _mm512_setzero_ps();
          _mm512_storeu_si512(d + kk * kNR + c,
                              _mm512_permutexvar_epi16(
                                  inter, reinterpret_cast<__m512i>(_mm512_cvtne2ps_pbh(hi, lo))));
        }
      }
      continue;
    }
    if (b_rs == 1) {
      // x W^T, q k^T: column n of B is contiguous along k, so its pairs are already adjacent;
      // 16 columns x 32 k through one register transpose, padding columns zero.
      for (int nb = 0; nb < kNR; nb += 16) {
        for (int kb = 0; kb < kc; kb += 32) {
          const int nk = std::min(32, kc - kb);
          __m512 r[16];
          for (int i = 0; i < 16; ++i)
            r[i] = nb + i < nw ? pairs_from(B + (n0 + nb + i) * b_cs + k0 + kb, nk)
                               : _mm512_setzero_ps();
          transpose16(r);
          for (int j = 0; j < (nk + 1) / 2; ++j)
            _mm512_storeu_ps(reinterpret_cast<float*>(d + (kb / 2 + j) * kNR + nb), r[j]);
        }
      }
      continue;
    }
    for (int n = 0; n < kNR; ++n)  // general strides: not used by the layers, kept correct
      for (int k = 0; k < kc; k += 2) {
        const float* src = B + (n0 + n) * b_cs + k0 * b_rs;
        d[(k / 2) * kNR + n] =
            n >= nw ? 0u : bf16_pair(src[k * b_rs], k + 1 < kc ? src[(k + 1) * b_rs] : 0.f);
      }
  }
}

template <int MR, int NV>
void kernel_bf16(int kp, const uint32_t* Ap, int lda, const uint32_t* Bp, float* C, long ldc,
                 int ncols, float alpha, bool load_c, const float* bias) {
  __m512 acc[MR][NV];
  for (int r = 0; r < MR; ++r)
    for (int v = 0; v < NV; ++v) acc[r][v] = _mm512_setzero_ps();
  for (int kk = 0; kk < kp; ++kk) {
    __m512bh b[NV];
    for (int v = 0; v < NV; ++v)
      b[v] = reinterpret_cast<__m512bh>(_mm512_loadu_si512(Bp + kk * kNR + 16 * v));
    for (int r = 0; r < MR; ++r) {
      const __m512bh a =
          reinterpret_cast<__m512bh>(_mm512_set1_epi32(static_cast<int>(Ap[r * lda + kk])));
      for (int v = 0; v < NV; ++v) acc[r][v] = _mm512_dpbf16_ps(acc[r][v], a, b[v]);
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

template <int NV, int MR>
void kernel_bf16_rows(int m, int kp, const uint32_t* Ap, int lda, const uint32_t* Bp, float* C,
                      long ldc, int ncols, float alpha, bool load_c, const float* bias) {
  if constexpr (MR > 0) {
    if (m == MR)
      kernel_bf16<MR, NV>(kp, Ap, lda, Bp, C, ldc, ncols, alpha, load_c, bias);
    else
      kernel_bf16_rows<NV, MR - 1>(m, kp, Ap, lda, Bp, C, ldc, ncols, alpha, load_c, bias);
  }
}

template <int NV>
void panel_rows_bf16(int mb, int kp, const uint32_t* Ap, const uint32_t* Bp, float* C, long ldc,
                     int ncols, float alpha, bool load_c, const float* bias) {
  constexpr int MR = rows_for(NV);
  for (int i = 0; i < mb; i += MR) {
    const int m = std::min(MR, mb - i);
    const uint32_t* a = Ap + static_cast<std::size_t>(i) * kp;
    float* c = C + i * ldc;
    if (m == MR)
      kernel_bf16<MR, NV>(kp, a, kp, Bp, c, ldc, ncols, alpha, load_c, bias);
    else
      kernel_bf16_rows<NV, MR - 1>(m, kp, a, kp, Bp, c, ldc, ncols, alpha, load_c, bias);
  }
}

void gemm_panels_bf16(int M, int N, int K, float alpha, const float* A, long a_rs, long a_cs,
                      const float* B, long b_rs, long b_cs, bool accumulate, const float* bias,
                      float* C, long ldc, int p0, int p1) {
  thread_local std::vector<uint32_t, Eigen::aligned_allocator<uint32_t>> packed_a, packed_b;
  const int kpmax = (std::min(K, kKC) + 1) / 2;
  const std::size_t need_b = static_cast<std::size_t>(p1 - p0) * kpmax * kNR;
  const std::size_t need_a = static_cast<std::size_t>(kMC) * kpmax;
  if (packed_b.size() < need_b) packed_b.resize(need_b);
  if (packed_a.size() < need_a) packed_a.resize(need_a);
  for (int k0 = 0; k0 < K; k0 += kKC) {
    const int kc = std::min(kKC, K - k0), kp = (kc + 1) / 2;
    pack_b_bf16(packed_b.data(), B, b_rs, b_cs, k0, kc, N, p0, p1);
    const bool first = k0 == 0;
    const bool load_c = first ? accumulate : true;
    for (int i0 = 0; i0 < M; i0 += kMC) {
      const int mb = std::min(kMC, M - i0);
      pack_a_bf16(packed_a.data(), A, a_rs, a_cs, i0, mb, k0, kc);
      for (int p = p0; p < p1; ++p) {
        const int n0 = p * kNR, ncols = std::min(kNR, N - n0);
        const uint32_t* Bp = packed_b.data() + static_cast<std::size_t>(p - p0) * kp * kNR;
        const float* bp = first && bias ? bias + n0 : nullptr;
        float* c = C + i0 * ldc + n0;
        switch ((ncols + 15) / 16) {
          case 4:
            panel_rows_bf16<4>(mb, kp, packed_a.data(), Bp, c, ldc, ncols, alpha, load_c, bp);
            break;
          case 3:
            panel_rows_bf16<3>(mb, kp, packed_a.data(), Bp, c, ldc, ncols, alpha, load_c, bp);
            break;
          case 2:
            panel_rows_bf16<2>(mb, kp, packed_a.data(), Bp, c, ldc, ncols, alpha, load_c, bp);
            break;
          default:
            panel_rows_bf16<1>(mb, kp, packed_a.data(), Bp, c, ldc, ncols, alpha, load_c, bp);
        }
      }
    }
  }
}
#endif  // __AVX512BF16__

}  // namespace

void gemm_f32(MatmulPrecision mm, int M, int N, int K, float alpha, const float* A, long a_rs,
              long a_cs, const float* B, long b_rs, long b_cs, bool accumulate, const float* bias,
              float* C, long ldc) {
  if (M <= 0 || N <= 0) return;
  if (K <= 0) {
    for (int i = 0; i < M; ++i)
      for (int j = 0; j < N; ++j) {
        float& c = C[i * ldc + j];
        c = (accumulate ? c : 0.f) + (bias ? bias[j] : 0.f);
      }
    return;
  }
  const int panels = (N + kNR - 1) / kNR;
  // A product called outside any parallel region (batch 1: nothing else to split) shares its
  // column panels among the threads; every element is computed by the same code either way,
  // so the result does not depend on the thread count.
  const bool bf16 = mm == MatmulPrecision::medium && bf16_matmul_available();
  auto run = [&](int p0, int p1) {
#ifdef __AVX512BF16__
    if (bf16) {
      gemm_panels_bf16(M, N, K, alpha, A, a_rs, a_cs, B, b_rs, b_cs, accumulate, bias, C, ldc, p0,
                       p1);
      return;
    }
#endif
    gemm_panels(M, N, K, alpha, A, a_rs, a_cs, B, b_rs, b_cs, accumulate, bias, C, ldc, p0, p1);
  };
  const int threads = omp_in_parallel() ? 1 : std::min(omp_get_max_threads(), panels);
  if (threads > 1 && 2.0 * M * N * K >= 2e6) {
#pragma omp parallel num_threads(threads)
    {
      const int t = omp_get_thread_num(), nt = omp_get_num_threads();
      run(panels * t / nt, panels * (t + 1) / nt);
    }
    return;
  }
  run(0, panels);
}

#else  // no AVX-512: Eigen's product

void gemm_f32(MatmulPrecision, int M, int N, int K, float alpha, const float* A, long a_rs,
              long a_cs, const float* B, long b_rs, long b_cs, bool accumulate, const float* bias,
              float* C, long ldc) {
  gemm_eigen(M, N, K, alpha, A, a_rs, a_cs, B, b_rs, b_cs, accumulate, bias, C, ldc);
}

#endif

}  // namespace anymorph::policy
