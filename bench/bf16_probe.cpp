// The question behind --matmul-precision medium: how much faster would the policy core's GEMM be
// in bfloat16 (AVX512-BF16 vdpbf16ps, fp32 accumulation) than in fp32, and how far off is it?
// Results: bench/results/2026-12-15-bf16.md.
// policy/kernels/gemm.cpp's inner block (6 x 64 of C in 24 zmm registers, B packed, A broadcast)
// written both ways, on data that stays in L1: the ceiling of either kernel on this CPU, not a
// GEMM. Not part of the build: g++ -O3 -march=native -o /tmp/bf16_probe bench/bf16_probe.cpp
#include <immintrin.h>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

// fp32: C(6x64) += A(6xK) B(Kx64); A row-major (lda K), B packed [K][64]
__attribute__((noinline)) void k_f32(int K, const float* A, const float* B, float* C) {
  __m512 c[6][4];
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 4; ++j) c[i][j] = _mm512_loadu_ps(C + i * 64 + 16 * j);
  for (int k = 0; k < K; ++k) {
    __m512 b0 = _mm512_loadu_ps(B + k * 64), b1 = _mm512_loadu_ps(B + k * 64 + 16),
           b2 = _mm512_loadu_ps(B + k * 64 + 32), b3 = _mm512_loadu_ps(B + k * 64 + 48);
    for (int i = 0; i < 6; ++i) {
      __m512 a = _mm512_set1_ps(A[i * K + k]);
      c[i][0] = _mm512_fmadd_ps(a, b0, c[i][0]);
      c[i][1] = _mm512_fmadd_ps(a, b1, c[i][1]);
      c[i][2] = _mm512_fmadd_ps(a, b2, c[i][2]);
      c[i][3] = _mm512_fmadd_ps(a, b3, c[i][3]);
    }
  }
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 4; ++j) _mm512_storeu_ps(C + i * 64 + 16 * j, c[i][j]);
}
// bf16: A as pairs (uint32 per (i, k/2)), B packed [K/2][64 cols][2]
__attribute__((noinline)) void k_bf16(int K, const uint32_t* A, const uint16_t* B, float* C) {
  __m512 c[6][4];
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 4; ++j) c[i][j] = _mm512_loadu_ps(C + i * 64 + 16 * j);
  for (int k = 0; k < K / 2; ++k) {
    const uint16_t* bp = B + k * 128;
    __m512bh b0 = (__m512bh)_mm512_loadu_si512(bp), b1 = (__m512bh)_mm512_loadu_si512(bp + 32),
             b2 = (__m512bh)_mm512_loadu_si512(bp + 64), b3 = (__m512bh)_mm512_loadu_si512(bp + 96);
    for (int i = 0; i < 6; ++i) {
      __m512bh a = (__m512bh)_mm512_set1_epi32((int)A[i * (K / 2) + k]);
      c[i][0] = _mm512_dpbf16_ps(c[i][0], a, b0);
      c[i][1] = _mm512_dpbf16_ps(c[i][1], a, b1);
      c[i][2] = _mm512_dpbf16_ps(c[i][2], a, b2);
      c[i][3] = _mm512_dpbf16_ps(c[i][3], a, b3);
    }
  }
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 4; ++j) _mm512_storeu_ps(C + i * 64 + 16 * j, c[i][j]);
}
// Round to nearest even (finite inputs only).
static uint16_t to_bf16(float x) {
  uint32_t u;
  memcpy(&u, &x, 4);
  u += 0x7fff + ((u >> 16) & 1);
  return u >> 16;
}

int main() {
  const int K = 256;
  std::vector<float> A(6 * K), B(K * 64), C(6 * 64, 0), C2(6 * 64, 0);
  srand(1);
  for (auto& x : A) x = rand() / (float)RAND_MAX - 0.5f;
  for (auto& x : B) x = rand() / (float)RAND_MAX - 0.5f;
  std::vector<uint32_t> Ab(6 * K / 2);
  std::vector<uint16_t> Bb(K * 64);
  for (int i = 0; i < 6; ++i)
    for (int k = 0; k < K / 2; ++k)
      Ab[i * (K / 2) + k] =
          to_bf16(A[i * K + 2 * k]) | ((uint32_t)to_bf16(A[i * K + 2 * k + 1]) << 16);
  for (int k = 0; k < K / 2; ++k)
    for (int j = 0; j < 64; ++j) {
      Bb[k * 128 + 2 * j] = to_bf16(B[(2 * k) * 64 + j]);
      Bb[k * 128 + 2 * j + 1] = to_bf16(B[(2 * k + 1) * 64 + j]);
    }
  // accuracy of one block
  k_f32(K, A.data(), B.data(), C.data());
  k_bf16(K, Ab.data(), Bb.data(), C2.data());
  double worst = 0, scale = 0;
  for (int i = 0; i < 6 * 64; ++i) {
    worst = std::fmax(worst, std::fabs(C[i] - C2[i]));
    scale = std::fmax(scale, std::fabs(C[i]));
  }
  printf("bf16 vs f32 block: max abs diff %.3g, max |C| %.3g (rel %.3g)\n", worst, scale,
         worst / scale);
  const long reps = 2000000;
  for (int t = 0; t < 3; ++t) {
    auto t0 = std::chrono::steady_clock::now();
    for (long r = 0; r < reps; ++r) k_f32(K, A.data(), B.data(), C.data());
    double s1 = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    t0 = std::chrono::steady_clock::now();
    for (long r = 0; r < reps; ++r) k_bf16(K, Ab.data(), Bb.data(), C2.data());
    double s2 = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    double fl = 2.0 * 6 * 64 * K * reps;
    printf("f32 %.1f GFLOP/s   bf16 %.1f GFLOP/s   ratio %.2f\n", fl / s1 / 1e9, fl / s2 / 1e9,
           s1 / s2);
  }
  printf("(checksum %g %g)\n", C[0], C2[0]);  // keeps the timed loops from being dropped
}
