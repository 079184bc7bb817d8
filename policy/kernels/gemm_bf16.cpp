// MatmulPrecision::medium (gemm.h): products on bfloat16 operands with float accumulation, the
// AVX512-BF16 counterpart of gemm.cpp's float kernel (same panels, blocks and epilogue).
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "policy/kernels/gemm_block.h"

#ifdef __AVX512BF16__
namespace anymorph::policy::gemm_detail {
namespace {
// Both operands are rounded to bf16 (nearest even) while packed; each vdpbf16ps lane adds the
// products of one pair of k to its fp32 accumulator. Packed A: pairs (uint32 = (A(i, 2kk),
// A(i, 2kk+1))), pair (r, kk) of a block at r * rs + kk * ks (PackedA). Packed B: per pair kk, 64
// columns of 2 bf16 (uint32 per column).

// Where pair (r, kk) of a packed block of A lies: rows of pairs (rs = kp, ks = 1) when A is
// row-major, pairs of rows (rs = 1, ks = the block's rows rounded up to 16) when A^T is: each
// packing then reads its source in order.
struct PackedA {
  long rs, ks;
};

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

// dst[j] = the pair (r0[j], r1[j]) for the lanes in m, zero elsewhere; r1 null: (r0[j], 0). Two
// rows of a row-major operand, interleaved: pairs along its row index.
inline void interleave_rows(uint32_t* dst, const float* r0, const float* r1, __mmask16 m) {
  // 16-bit element 2j of the result is lo[j], 2j + 1 is hi[j]
  const __m512i inter = _mm512_set_epi16(31, 15, 30, 14, 29, 13, 28, 12, 27, 11, 26, 10, 25, 9, 24,
                                         8, 23, 7, 22, 6, 21, 5, 20, 4, 19, 3, 18, 2, 17, 1, 16, 0);
  const __m512 lo = _mm512_maskz_loadu_ps(m, r0);
  const __m512 hi = r1 ? _mm512_maskz_loadu_ps(m, r1) : _mm512_setzero_ps();
  _mm512_storeu_si512(
      dst, _mm512_permutexvar_epi16(inter, reinterpret_cast<__m512i>(_mm512_cvtne2ps_pbh(hi, lo))));
}

// The cache lines of n floats from p, requested ahead of their packing: packed operands are
// read once, mostly from L3 or memory (a layer's activations outgrow L2), and the hardware
// prefetcher alone leaves the packing stalled on loads.
inline void prefetch_floats(const float* p, int n) {
  for (int i = 0; i < n; i += 16) _mm_prefetch(reinterpret_cast<const char*>(p + i), _MM_HINT_T0);
}

// Up to 32 contiguous floats (n of them, the rest zero) as pairs.
inline __m512 pairs_from(const float* src, int n) {
  return pairs_of(_mm512_maskz_loadu_ps(lanes(n), src),
                  _mm512_maskz_loadu_ps(lanes(n - 16), src + 16));
}

// A [i0, i0 + mb) x [k0, k0 + kc) into dst as kp = ceil(kc / 2) pairs per row (an odd kc's last
// pair has a zero partner); returns the layout.
PackedA pack_a_bf16(uint32_t* dst, const float* A, long a_rs, long a_cs, int i0, int mb, int k0,
                    int kc) {
  const int kp = (kc + 1) / 2;
  if (a_cs == 1) {
    constexpr int ahead = 4;  // rows
    for (int r = 0; r < mb; ++r) {
      const float* src = A + (i0 + r) * a_rs + k0;
      if (r + ahead < mb) prefetch_floats(src + ahead * a_rs, kc);
      float* d = reinterpret_cast<float*>(dst + static_cast<std::size_t>(r) * kp);
      for (int k = 0; k < kc; k += 32)
        _mm512_mask_storeu_ps(d + k / 2, lanes((std::min(32, kc - k) + 1) / 2),
                              pairs_from(src + k, kc - k));
    }
    return {kp, 1};
  }
  if (a_rs == 1) {
    // A^T stored row-major (dy^T x, p^T dc): rows k and k + 1 of A^T interleaved are pair kk of
    // 16 consecutive rows of A.
    const long ks = (mb + 15) / 16 * 16;
    constexpr int ahead = 4;  // pairs of rows
    for (int kk = 0; kk < kp; ++kk) {
      const float* r0 = A + (k0 + 2 * kk) * a_cs + i0;
      const float* r1 = 2 * kk + 1 < kc ? r0 + a_cs : nullptr;
      if (2 * (kk + ahead) + 1 < kc) {
        prefetch_floats(r0 + 2 * ahead * a_cs, mb);
        prefetch_floats(r0 + (2 * ahead + 1) * a_cs, mb);
      }
      for (int rb = 0; rb < mb; rb += 16)
        interleave_rows(dst + kk * ks + rb, r0 + rb, r1 ? r1 + rb : nullptr, lanes(mb - rb));
    }
    return {1, ks};
  }
  for (int r = 0; r < mb; ++r)  // general strides: not used by the layers, kept correct
    for (int k = 0; k < kc; k += 2) {
      const float* a = A + (i0 + r) * a_rs;
      dst[static_cast<std::size_t>(r) * kp + k / 2] =
          bf16_pair(a[(k0 + k) * a_cs], k + 1 < kc ? a[(k0 + k + 1) * a_cs] : 0.f);
    }
  return {kp, 1};
}

// B [k0, k0 + kc) x panels [p0, p1) into dst: panel p at dst + (p - p0) * kp * 64, pair kk of
// column j at [kk * 64 + j]; zero past N and past kc.
void pack_b_bf16(uint32_t* dst, const float* B, long b_rs, long b_cs, int k0, int kc, int N, int p0,
                 int p1) {
  const int kp = (kc + 1) / 2;
  for (int p = p0; p < p1; ++p) {
    uint32_t* d = dst + static_cast<std::size_t>(p - p0) * kp * kNR;
    const int n0 = p * kNR, nw = std::min(kNR, N - n0);
    if (b_cs == 1) {
      constexpr int ahead = 4;  // pairs of rows
      for (int kk = 0; kk < kp; ++kk) {
        const float* r0 = B + (k0 + 2 * kk) * b_rs + n0;
        const float* r1 = 2 * kk + 1 < kc ? r0 + b_rs : nullptr;
        if (2 * (kk + ahead) + 1 < kc) {
          prefetch_floats(r0 + 2 * ahead * b_rs, nw);
          prefetch_floats(r0 + (2 * ahead + 1) * b_rs, nw);
        }
        for (int c = 0; c < kNR; c += 16)
          interleave_rows(d + kk * kNR + c, r0 + c, r1 ? r1 + c : nullptr, lanes(nw - c));
      }
      continue;
    }
    if (b_rs == 1) {
      // x W^T, q k^T: column n of B is contiguous along k, so its pairs are already adjacent;
      // 16 columns x 32 k through one register transpose, padding columns zero.
      for (int nb = 0; nb < kNR; nb += 16) {
        if (nb >= nw) {  // padding columns only (the last panel of q k^T over 133 keys)
          for (int kk = 0; kk < kp; ++kk) std::fill_n(d + kk * kNR + nb, 16, 0u);
          continue;
        }
        for (int kb = 0; kb < kc; kb += 32) {
          const int nk = std::min(32, kc - kb);
          __m512 r[16];
          for (int i = 0; i < 16; ++i) {
            if (nb + i >= nw) {
              r[i] = _mm512_setzero_ps();
              continue;
            }
            const float* src = B + (n0 + nb + i) * b_cs + k0 + kb;
            if (kb + 64 < kc) prefetch_floats(src + 64, 32);
            r[i] = pairs_from(src, nk);
          }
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
void kernel_bf16(int kp, const uint32_t* Ap, PackedA la, const uint32_t* Bp, float* C, long ldc,
                 int ncols, float alpha, bool load_c, const float* bias) {
  prefetch_block<MR, NV>(C, ldc, ncols);
  __m512 acc[MR][NV];
  for (int r = 0; r < MR; ++r)
    for (int v = 0; v < NV; ++v) acc[r][v] = _mm512_setzero_ps();
  for (int kk = 0; kk < kp; ++kk) {
    __m512bh b[NV];
    for (int v = 0; v < NV; ++v)
      b[v] = reinterpret_cast<__m512bh>(_mm512_loadu_si512(Bp + kk * kNR + 16 * v));
    for (int r = 0; r < MR; ++r) {
      const __m512bh a = reinterpret_cast<__m512bh>(
          _mm512_set1_epi32(static_cast<int>(Ap[r * la.rs + kk * la.ks])));
      for (int v = 0; v < NV; ++v) acc[r][v] = _mm512_dpbf16_ps(acc[r][v], a, b[v]);
    }
  }
  store_block<MR, NV>(acc, C, ldc, ncols, alpha, load_c, bias);
}

// The columns of panels [p0, p1) of C; block_of_b(k0, kc) gives the packed panels of rows
// [k0, k0 + kc) of B, panel p0 first, each kp * 64 pairs after the previous.
template <class BlockOf>
void gemm_blocks_bf16(int M, int N, int K, float alpha, const float* A, long a_rs, long a_cs,
                      bool accumulate, const float* bias, float* C, long ldc, int p0, int p1,
                      BlockOf&& block_of_b) {
  thread_local std::vector<uint32_t, Eigen::aligned_allocator<uint32_t>> packed_a;
  const int kpmax = (std::min(K, kKC) + 1) / 2;
  const std::size_t need_a = static_cast<std::size_t>(kMC) * kpmax;  // kMC: a multiple of 16
  if (packed_a.size() < need_a) packed_a.resize(need_a);
  for (int k0 = 0; k0 < K; k0 += kKC) {
    const int kc = std::min(kKC, K - k0), kp = (kc + 1) / 2;
    const uint32_t* blk = block_of_b(k0, kc);
    const bool first = k0 == 0;
    const bool load_c = first ? accumulate : true;
    for (int i0 = 0; i0 < M; i0 += kMC) {
      const int mb = std::min(kMC, M - i0);
      const PackedA la = pack_a_bf16(packed_a.data(), A, a_rs, a_cs, i0, mb, k0, kc);
      for (int p = p0; p < p1; ++p) {
        const int n0 = p * kNR, ncols = std::min(kNR, N - n0);
        const uint32_t* Bp = blk + static_cast<std::size_t>(p - p0) * kp * kNR;
        const float* bp = first && bias ? bias + n0 : nullptr;
        float* c = C + i0 * ldc + n0;
        for_row_blocks(ncols, mb, [&](auto nv, auto rows, int i) {
          kernel_bf16<decltype(rows)::value, decltype(nv)::value>(
              kp, packed_a.data() + i * la.rs, la, Bp, c + i * ldc, ldc, ncols, alpha, load_c, bp);
        });
      }
    }
  }
}

// Block k0 / kKC of a whole packed B: at k0 / 2 * panels * 64 pairs (every block but the last
// has kKC rows, an even number).
std::size_t block_offset_bf16(int k0, int N) {
  return static_cast<std::size_t>(k0 / 2) * ((N + kNR - 1) / kNR) * kNR;
}

}  // namespace

void gemm_panels_bf16(int M, int N, int K, float alpha, const float* A, long a_rs, long a_cs,
                      const float* B, long b_rs, long b_cs, bool accumulate, const float* bias,
                      float* C, long ldc, int p0, int p1) {
  thread_local std::vector<uint32_t, Eigen::aligned_allocator<uint32_t>> packed_b;
  const std::size_t need_b = static_cast<std::size_t>(p1 - p0) * ((std::min(K, kKC) + 1) / 2) * kNR;
  if (packed_b.size() < need_b) packed_b.resize(need_b);
  gemm_blocks_bf16(M, N, K, alpha, A, a_rs, a_cs, accumulate, bias, C, ldc, p0, p1,
                   [&](int k0, int kc) -> const uint32_t* {
                     pack_b_bf16(packed_b.data(), B, b_rs, b_cs, k0, kc, N, p0, p1);
                     return packed_b.data();
                   });
}

std::size_t packed_b_bf16_size(int K, int N) {
  const int full = K / kKC * kKC, rest = K - full;
  return block_offset_bf16(full, N) + block_offset_bf16((rest + 1) / 2 * 2, N);
}

void pack_b_bf16_blocks(uint32_t* dst, const float* B, long b_rs, long b_cs, int K, int N) {
  const int panels = (N + kNR - 1) / kNR;
  for (int k0 = 0; k0 < K; k0 += kKC)
    pack_b_bf16(dst + block_offset_bf16(k0, N), B, b_rs, b_cs, k0, std::min(kKC, K - k0), N, 0,
                panels);
}

void gemm_panels_bf16_packed(int M, int N, int K, float alpha, const float* A, long a_rs, long a_cs,
                             const uint32_t* Bp, bool accumulate, const float* bias, float* C,
                             long ldc, int p0, int p1) {
  gemm_blocks_bf16(M, N, K, alpha, A, a_rs, a_cs, accumulate, bias, C, ldc, p0, p1,
                   [&](int k0, int kc) -> const uint32_t* {
                     return Bp + block_offset_bf16(k0, N) +
                            static_cast<std::size_t>(p0) * ((kc + 1) / 2) * kNR;
                   });
}
}  // namespace anymorph::policy::gemm_detail
#endif  // __AVX512BF16__
