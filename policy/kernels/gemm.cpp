#include "policy/kernels/gemm.h"

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <omp.h>

#include "policy/kernels/gemm_block.h"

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
using namespace gemm_detail;

// B [k0, k0 + kc) x [0, N) into panels of 64 columns, each kc rows of 64 contiguous floats.
// A panel's columns past N are zero up to the next multiple of 16 (the kernel reads whole vectors,
// only as many as the panel's columns need, and needs no column tail in its loop), and are left
// as they were beyond. Panels [p0, p1) only; dst holds them from its start.
void pack_b(float* dst, const float* B, long b_rs, long b_cs, int k0, int kc, int N, int p0,
            int p1) {
  for (int p = p0; p < p1; ++p) {
    float* d = dst + static_cast<std::size_t>(p - p0) * kc * kNR;
    const int n0 = p * kNR, nw = std::min(kNR, N - n0), nv = (nw + 15) / 16 * 16;
    if (b_cs == 1) {
      for (int k = 0; k < kc; ++k) {
        const float* src = B + (k0 + k) * b_rs + n0;
        for (int c = 0; c < nv; c += 16)
          _mm512_store_ps(d + k * kNR + c, _mm512_maskz_loadu_ps(lanes(nw - c), src + c));
      }
      continue;
    }
    if (b_rs == 1) {
      // Transposed operand (x W^T, q k^T): rows of B^T are contiguous along k. 16 x 16 blocks go
      // through registers, the tails as masked (zero) lanes and zero rows.
      for (int nb = 0; nb < nv; nb += 16) {
        const int rows = std::min(16, nw - nb);
        for (int kb = 0; kb < kc; kb += 16) {
          const float* src = B + (n0 + nb) * b_cs + k0 + kb;
          const int kn = std::min(16, kc - kb);
          __m512 r[16];
          if (rows == 16 && kn == 16) {  // unrolled whole, r stays in registers
            for (int i = 0; i < 16; ++i) r[i] = _mm512_loadu_ps(src + i * b_cs);
            transpose16(r);
            for (int j = 0; j < 16; ++j) _mm512_store_ps(d + (kb + j) * kNR + nb, r[j]);
            continue;
          }
          const __mmask16 m = lanes(kn);
          for (int i = 0; i < 16; ++i)
            r[i] = i < rows ? _mm512_maskz_loadu_ps(m, src + i * b_cs) : _mm512_setzero_ps();
          transpose16(r);
          for (int j = 0; j < kn; ++j) _mm512_store_ps(d + (kb + j) * kNR + nb, r[j]);
        }
      }
      continue;
    }
    for (int k = 0; k < kc; ++k) {  // neither stride is 1 (no layer's operand)
      float* row = d + k * kNR;
      for (int n = 0; n < nw; ++n) row[n] = B[(k0 + k) * b_rs + (n0 + n) * b_cs];
      std::fill(row + nw, row + nv, 0.f);
    }
  }
}

// C [MR, ncols] of one panel = alpha A [MR, kc] Bp [kc, 64] (+ bias) (+ C when load_c).
template <int MR, int NV>
void kernel(int kc, const float* A, long a_rs, long a_cs, const float* Bp, long ldbp, float* C,
            long ldc, int ncols, float alpha, bool load_c, const float* bias) {
  prefetch_block<MR, NV>(C, ldc, ncols);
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
  store_block<MR, NV>(acc, C, ldc, ncols, alpha, load_c, bias);
}

// Where one block of k of B's panels lies: panel p0 at base, the next panel stride floats on,
// rows ld apart.
struct BlockOfB {
  const float* base;
  long stride, ld;
};

// The columns of panels [p0, p1) of C; block_of_b(k0, kc) gives the panels of rows [k0, k0 + kc)
// of B.
template <class BlockOf>
void gemm_blocks(int M, int N, int K, float alpha, const float* A, long a_rs, long a_cs,
                 bool accumulate, const float* bias, float* C, long ldc, int p0, int p1,
                 BlockOf&& block_of_b) {
  for (int k0 = 0; k0 < K; k0 += kKC) {
    const int kc = std::min(kKC, K - k0);
    const BlockOfB blk = block_of_b(k0, kc);
    const bool first = k0 == 0;
    const bool load_c = first ? accumulate : true;
    const float* a = A + k0 * a_cs;
    for (int i0 = 0; i0 < M; i0 += kMC) {
      const int i1 = std::min(M, i0 + kMC);
      for (int p = p0; p < p1; ++p) {
        const int n0 = p * kNR, ncols = std::min(kNR, N - n0);
        const float* Bp = blk.base + (p - p0) * blk.stride;
        const float* bp = first && bias ? bias + n0 : nullptr;
        float* c = C + n0;
        for_row_blocks(ncols, i1 - i0, [&](auto nv, auto rows, int i) {
          kernel<decltype(rows)::value, decltype(nv)::value>(kc, a + (i0 + i) * a_rs, a_rs, a_cs,
                                                             Bp, blk.ld, c + (i0 + i) * ldc, ldc,
                                                             ncols, alpha, load_c, bp);
        });
      }
    }
  }
}

// The columns of panels [p0, p1) of C.
void gemm_panels(int M, int N, int K, float alpha, const float* A, long a_rs, long a_cs,
                 const float* B, long b_rs, long b_cs, bool accumulate, const float* bias, float* C,
                 long ldc, int p0, int p1) {
  // Per-thread scratch for the packed B, grown once: a cache, not state (results do not depend
  // on what it held before).
  thread_local std::vector<float, Eigen::aligned_allocator<float>> packed;
  // A row-major B whose columns fill whole vectors is read in place (dy^T x, p v): the kernel
  // then needs neither padding nor a copy, and the per-sample products would pay for the copy.
  const bool direct = b_cs == 1 && N % 16 == 0;
  const std::size_t need = direct ? 0 : static_cast<std::size_t>(p1 - p0) * std::min(K, kKC) * kNR;
  if (packed.size() < need) packed.resize(need);
  gemm_blocks(M, N, K, alpha, A, a_rs, a_cs, accumulate, bias, C, ldc, p0, p1,
              [&](int k0, int kc) -> BlockOfB {
                if (direct) return {B + k0 * b_rs + p0 * kNR, kNR, b_rs};
                pack_b(packed.data(), B, b_rs, b_cs, k0, kc, N, p0, p1);
                return {packed.data(), static_cast<long>(kc) * kNR, kNR};
              });
}

// run(p0, p1) over the column panels of an M x N x K product: shared among the threads when
// called outside any parallel region (batch 1: nothing else to split) and large enough; every
// element is computed by the same code either way, so the result does not depend on the thread
// count.
template <class Run>
void split_panels(int M, int N, int K, Run&& run) {
  const int panels = (N + kNR - 1) / kNR;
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

// C for K <= 0: the bias and/or the old C only.
void no_product(int M, int N, bool accumulate, const float* bias, float* C, long ldc) {
  for (int i = 0; i < M; ++i)
    for (int j = 0; j < N; ++j) {
      float& c = C[i * ldc + j];
      c = (accumulate ? c : 0.f) + (bias ? bias[j] : 0.f);
    }
}

}  // namespace

void gemm_f32([[maybe_unused]] MatmulPrecision mm, int M, int N, int K, float alpha, const float* A,
              long a_rs, long a_cs, const float* B, long b_rs, long b_cs, bool accumulate,
              const float* bias, float* C, long ldc) {
  if (M <= 0 || N <= 0) return;
  if (K <= 0) return no_product(M, N, accumulate, bias, C, ldc);
  split_panels(M, N, K, [&](int p0, int p1) {
#ifdef __AVX512BF16__
    if (mm == MatmulPrecision::medium) {
      gemm_panels_bf16(M, N, K, alpha, A, a_rs, a_cs, B, b_rs, b_cs, accumulate, bias, C, ldc, p0,
                       p1);
      return;
    }
#endif
    gemm_panels(M, N, K, alpha, A, a_rs, a_cs, B, b_rs, b_cs, accumulate, bias, C, ldc, p0, p1);
  });
}

void pack_b(MatmulPrecision mm, PackedB& out, int K, int N, const float* B, long b_rs, long b_cs) {
  out.K = K;
  out.N = N;
  out.precision = mm;
  const int panels = (N + kNR - 1) / kNR;
  // Repacked into the same sizes every pass (a sample's memory panels): the packing writes every
  // element a product reads, so the buffers are resized, not cleared and zero-filled anew (98 KB
  // of memset a sample and pass at the paper's size).
#ifdef __AVX512BF16__
  if (mm == MatmulPrecision::medium) {
    out.f32.clear();
    out.bf16.resize(packed_b_bf16_size(K, N));
    pack_b_bf16_blocks(out.bf16.data(), B, b_rs, b_cs, K, N);
    return;
  }
#endif
  out.bf16.clear();
  // Block k0 / kKC at k0 * panels * kNR, its panels kc * kNR apart (gemm_f32_packed).
  out.f32.resize(static_cast<std::size_t>(K) * panels * kNR);
  for (int k0 = 0; k0 < K; k0 += kKC)
    pack_b(out.f32.data() + static_cast<std::size_t>(k0) * panels * kNR, B, b_rs, b_cs, k0,
           std::min(kKC, K - k0), N, 0, panels);
}

void gemm_f32_packed(int M, float alpha, const float* A, long a_rs, long a_cs, const PackedB& B,
                     bool accumulate, const float* bias, float* C, long ldc) {
  const int N = B.N, K = B.K, panels = (N + kNR - 1) / kNR;
  if (M <= 0 || N <= 0) return;
  if (K <= 0) return no_product(M, N, accumulate, bias, C, ldc);
  split_panels(M, N, K, [&](int p0, int p1) {
#ifdef __AVX512BF16__
    if (B.precision == MatmulPrecision::medium) {
      gemm_panels_bf16_packed(M, N, K, alpha, A, a_rs, a_cs, B.bf16.data(), accumulate, bias, C,
                              ldc, p0, p1);
      return;
    }
#endif
    gemm_blocks(M, N, K, alpha, A, a_rs, a_cs, accumulate, bias, C, ldc, p0, p1,
                [&](int k0, int kc) -> BlockOfB {
                  const float* blk = B.f32.data() + static_cast<std::size_t>(k0) * panels * kNR;
                  return {blk + static_cast<long>(p0) * kc * kNR, static_cast<long>(kc) * kNR, kNR};
                });
  });
}

#else  // no AVX-512: Eigen's product

void gemm_f32(MatmulPrecision, int M, int N, int K, float alpha, const float* A, long a_rs,
              long a_cs, const float* B, long b_rs, long b_cs, bool accumulate, const float* bias,
              float* C, long ldc) {
  gemm_eigen(M, N, K, alpha, A, a_rs, a_cs, B, b_rs, b_cs, accumulate, bias, C, ldc);
}

void pack_b(MatmulPrecision mm, PackedB& out, int K, int N, const float* B, long b_rs, long b_cs) {
  out.K = K;
  out.N = N;
  out.precision = mm;
  out.bf16.clear();
  out.f32.resize(static_cast<std::size_t>(K) * N);  // row-major
  for (int k = 0; k < K; ++k)
    for (int n = 0; n < N; ++n)
      out.f32[static_cast<std::size_t>(k) * N + n] = B[k * b_rs + n * b_cs];
}

void gemm_f32_packed(int M, float alpha, const float* A, long a_rs, long a_cs, const PackedB& B,
                     bool accumulate, const float* bias, float* C, long ldc) {
  gemm_eigen(M, B.N, B.K, alpha, A, a_rs, a_cs, B.f32.data(), B.N, 1, accumulate, bias, C, ldc);
}

#endif

namespace {
// The entry of (w, out) in a PackedWeights' list, or null; const or not as the list.
template <class Entries>
auto* entry_of(Entries& entries, std::size_t w, int out) {
  for (auto& [key, b] : entries)
    if (key.first == w && key.second == out) return &b;
  return decltype(&entries.front().second){nullptr};
}
}  // namespace

void PackedWeights::pack(MatmulPrecision mm, const float* P, std::size_t w, int in, int out) {
  PackedB* b = entry_of(transposed_, w, out);
  if (!b) b = &transposed_.emplace_back(std::pair{w, out}, PackedB{}).second;
  pack_b(mm, *b, in, out, P + w, 1, in);  // B = W^T: (k, n) is W[n, k]
}

void PackedWeights::pack_w(MatmulPrecision mm, const float* P, std::size_t w, int in, int out) {
  PackedB* b = entry_of(plain_, w, out);
  if (!b) b = &plain_.emplace_back(std::pair{w, out}, PackedB{}).second;
  pack_b(mm, *b, out, in, P + w, in, 1);  // B = W: (k, n) is W[k, n]
}

const PackedB* PackedWeights::find(std::size_t w, int out) const {
  return entry_of(transposed_, w, out);
}

const PackedB* PackedWeights::find_w(std::size_t w, int out) const {
  return entry_of(plain_, w, out);
}

}  // namespace anymorph::policy
