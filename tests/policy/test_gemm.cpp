// policy/kernels/gemm.h: the float kernel (AVX-512 where compiled for it) against a
// double-accumulated reference on every operand layout the layers use, with row and column tails, K
// beyond one packed block, accumulation, bias and alpha; the bfloat16 kernel
// (MatmulPrecision::medium) against the same reference on operands rounded to bfloat16, and B
// packed once (PackedB) giving the same bits as B packed per call; and the double path (Eigen).
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>
#include <type_traits>
#include <vector>

#include "policy/kernels/gemm.h"

using anymorph::policy::bf16_matmul_available;
using anymorph::policy::gemm;
using anymorph::policy::gemm_f32_packed;
using anymorph::policy::MatmulPrecision;
using anymorph::policy::pack_b;
using anymorph::policy::PackedB;

namespace {

struct Shape {
  int M, N, K;
};

// x rounded to the nearest bfloat16 (ties to even), for finite x: what `medium` multiplies.
double to_bf16(double x) {
  float f = static_cast<float>(x);
  uint32_t u;
  std::memcpy(&u, &f, 4);
  u = (u + 0x7fffu + ((u >> 16) & 1u)) & 0xffff0000u;
  std::memcpy(&f, &u, 4);
  return f;
}

// C = alpha A B (+ C) (+ bias), all in double, A and B read through the same strides.
template <class T>
std::vector<double> reference(const Shape& s, double alpha, const std::vector<T>& A, long a_rs,
                              long a_cs, const std::vector<T>& B, long b_rs, long b_cs,
                              bool accumulate, const std::vector<T>* bias, const std::vector<T>& C0,
                              long ldc, bool bf16) {
  auto op = [bf16](T x) { return bf16 ? to_bf16(double(x)) : double(x); };
  std::vector<double> C(C0.begin(), C0.end());
  for (int i = 0; i < s.M; ++i)
    for (int j = 0; j < s.N; ++j) {
      double acc = 0;
      for (int k = 0; k < s.K; ++k) acc += op(A[i * a_rs + k * a_cs]) * op(B[k * b_rs + j * b_cs]);
      double& c = C[i * ldc + j];
      c = alpha * acc + (accumulate ? c : 0.0) + (bias ? double((*bias)[j]) : 0.0);
    }
  return C;
}

// Element (i, j) of an R x C operand at i * rs + j * cs: layout 0 row-major, 1 transposed
// (column-major), 2 neither (both strides > 1; no layer uses it, the kernel must still be right),
// 3 row-major and dense (a B the float kernel may read in place). Row strides of 0-2 run past
// the used columns, as one head inside q|k|v does.
struct Strides {
  long rs, cs, size;
};
Strides strides_for(int layout, int R, int C, int pad) {
  if (layout == 3) return {C, 1, static_cast<long>(R) * C};
  if (layout == 0) return {C + pad, 1, static_cast<long>(R) * (C + pad)};
  if (layout == 1) return {1, R + pad, static_cast<long>(C) * (R + pad)};
  return {2, 2L * R + pad, static_cast<long>(C) * (2L * R + pad)};
}

template <class T>
void check_layouts(double tol, MatmulPrecision mm = MatmulPrecision::highest) {
  const bool bf16 = std::is_same_v<T, float> && anymorph::policy::bf16_products(mm);
  std::mt19937_64 g(7);
  std::normal_distribution<double> nd;
  const Shape shapes[] = {{1, 1, 1},      {5, 3, 7},       {6, 64, 128},  {13, 65, 33},
                          {133, 133, 64}, {150, 200, 300}, {7, 17, 600},  {145, 48, 16},
                          {133, 64, 133}, {40, 16, 513},   {17, 130, 31}, {1, 384, 128}};
  for (const Shape& s : shapes)
    for (int at = 0; at < 3; ++at)
      for (int bt = 0; bt < 4; ++bt)
        for (int mode = 0; mode < 3; ++mode) {  // 0: overwrite, 1: accumulate, 2: bias + alpha
          const Strides sa = strides_for(at, s.M, s.K, 3), sb = strides_for(bt, s.K, s.N, 5);
          const long ldc = s.N + 2;
          std::vector<T> A(sa.size), B(sb.size), C(static_cast<std::size_t>(s.M) * ldc), bias(s.N);
          for (auto* v : {&A, &B, &C, &bias})
            for (T& x : *v) x = static_cast<T>(nd(g));
          const bool acc = mode == 1;
          const double alpha = mode == 2 ? 0.125 : 1.0;
          const std::vector<T>* bp = mode == 2 ? &bias : nullptr;
          const std::vector<double> want =
              reference(s, alpha, A, sa.rs, sa.cs, B, sb.rs, sb.cs, acc, bp, C, ldc, bf16);
          std::vector<T> C_packed = C;
          gemm<T>(mm, s.M, s.N, s.K, static_cast<T>(alpha), A.data(), sa.rs, sa.cs, B.data(), sb.rs,
                  sb.cs, acc, bp ? bias.data() : nullptr, C.data(), ldc);
          if constexpr (std::is_same_v<T, float>) {
            // B packed once (a layer's weights) gives the very same bits as B packed per call.
            PackedB pb;
            pack_b(mm, pb, s.K, s.N, B.data(), sb.rs, sb.cs);
            gemm_f32_packed(s.M, static_cast<T>(alpha), A.data(), sa.rs, sa.cs, pb, acc,
                            bp ? bias.data() : nullptr, C_packed.data(), ldc);
            INFO("packed B: M " << s.M << " N " << s.N << " K " << s.K << " layouts " << at << bt
                                << " mode " << mode);
            REQUIRE(C_packed == C);
          }
          double worst = 0;
          for (int i = 0; i < s.M; ++i)
            for (int j = 0; j < ldc; ++j) {
              const double got = C[i * ldc + j], w = want[i * ldc + j];
              // Columns past N belong to someone else and must be untouched (exactly).
              if (j >= s.N) {
                REQUIRE(got == w);
                continue;
              }
              worst = std::max(worst, std::abs(got - w) / (1.0 + std::abs(w)));
            }
          INFO("M " << s.M << " N " << s.N << " K " << s.K << " A layout " << at << " B layout "
                    << bt << " mode " << mode << " worst " << worst);
          // The error of a K-term float sum grows like sqrt(K) eps.
          REQUIRE(worst < tol * std::sqrt(double(s.K)));
        }
}

}  // namespace

TEST_CASE("gemm in float matches a double reference on every layout, tail and mode") {
  check_layouts<float>(2e-6);
}

TEST_CASE("gemm at medium precision is the product of bfloat16-rounded operands in float") {
  // Against the reference on rounded operands the only error left is the float accumulation's;
  // a float product (no rounding) misses that reference by ~1e-3, so this fails if `medium`
  // silently multiplied in float, or rounded by truncation. Without AVX512-BF16 `medium` is
  // `highest` and the reference rounds nothing.
  check_layouts<float>(2e-6, MatmulPrecision::medium);
  if (!bf16_matmul_available()) WARN("no AVX512-BF16 in this build: medium computed as highest");
}

TEST_CASE("gemm at medium precision differs from highest by bfloat16's rounding") {
  if (!bf16_matmul_available()) return;
  std::mt19937_64 g(5);
  std::normal_distribution<float> nd;
  const int M = 50, N = 70, K = 256;
  std::vector<float> A(M * K), B(K * N), hi(M * N), med(M * N);
  for (auto* v : {&A, &B})
    for (float& x : *v) x = nd(g);
  gemm<float>(MatmulPrecision::highest, M, N, K, 1.f, A.data(), K, 1, B.data(), N, 1, false,
              nullptr, hi.data(), N);
  gemm<float>(MatmulPrecision::medium, M, N, K, 1.f, A.data(), K, 1, B.data(), N, 1, false, nullptr,
              med.data(), N);
  double worst = 0, scale = 0;
  for (int i = 0; i < M * N; ++i) {
    worst = std::max(worst, double(std::abs(hi[i] - med[i])));
    scale = std::max(scale, double(std::abs(hi[i])));
  }
  // bf16 keeps 8 significant bits: each product is off by up to ~2^-8 relative, and K random
  // terms add up to ~sqrt(K) of that against a sum of size ~sqrt(K).
  CHECK(worst / scale > 1e-4);
  CHECK(worst / scale < 2e-2);
}

TEST_CASE("gemm in double matches the reference to rounding") {
  check_layouts<double>(1e-14);
}

TEST_CASE("gemm with K = 0 gives the bias or leaves C, and an empty C is not touched") {
  std::vector<float> C = {1, 2, 3, 4}, bias = {10, 20};
  gemm<float>(MatmulPrecision::highest, 2, 2, 0, 1.f, nullptr, 0, 0, nullptr, 0, 0, true,
              bias.data(), C.data(), 2);
  CHECK(C == std::vector<float>{11, 22, 13, 24});
  gemm<float>(MatmulPrecision::highest, 2, 2, 0, 1.f, nullptr, 0, 0, nullptr, 0, 0, false, nullptr,
              C.data(), 2);
  CHECK(C == std::vector<float>{0, 0, 0, 0});
  gemm<float>(MatmulPrecision::highest, 0, 2, 3, 1.f, nullptr, 0, 0, nullptr, 0, 0, false, nullptr,
              nullptr, 2);
}

TEST_CASE("gemm results do not depend on what the scratch held before") {
  // The packing scratch is reused across calls; a small product after a large one must give
  // bit-identical results to the same product run first.
  std::mt19937_64 g(3);
  std::normal_distribution<float> nd;
  std::vector<float> A(40 * 70), B(70 * 90), big(300 * 300), C1(40 * 90), C2(40 * 90);
  for (auto* v : {&A, &B, &big})
    for (float& x : *v) x = nd(g);
  for (MatmulPrecision mm : {MatmulPrecision::highest, MatmulPrecision::medium}) {
    gemm<float>(mm, 40, 90, 70, 1.f, A.data(), 70, 1, B.data(), 90, 1, false, nullptr, C1.data(),
                90);
    std::vector<float> Cbig(300 * 300);
    gemm<float>(mm, 300, 300, 300, 1.f, big.data(), 300, 1, big.data(), 1, 300, false, nullptr,
                Cbig.data(), 300);
    gemm<float>(mm, 40, 90, 70, 1.f, A.data(), 70, 1, B.data(), 90, 1, false, nullptr, C2.data(),
                90);
    CHECK(C1 == C2);
  }
}

TEST_CASE("packed weights repack in place and are found by offset and rows") {
  // A model repacks its weights after every optimiser step: into the storage it already has.
  std::mt19937_64 g(4);
  std::normal_distribution<float> nd;
  std::vector<float> P(3 * 40 * 24 + 10);
  for (float& x : P) x = nd(g);
  for (MatmulPrecision mm : {MatmulPrecision::highest, MatmulPrecision::medium}) {
    anymorph::policy::PackedWeights w;
    w.pack(mm, P.data(), 10, 24, 120);  // all 3 x 40 rows (like q|k|v)
    w.pack(mm, P.data(), 10, 24, 40);   // the first 40 (like q)
    const PackedB* all = w.find(10, 120);
    const PackedB* q = w.find(10, 40);
    REQUIRE(all);
    REQUIRE(q);
    CHECK(all != q);
    CHECK(w.find(10, 80) == nullptr);
    CHECK(w.find(11, 40) == nullptr);
    const void* storage = all->f32.empty() ? static_cast<const void*>(all->bf16.data())
                                           : static_cast<const void*>(all->f32.data());
    // x W^T on the packed W equals gemm on W itself, before and after W changes
    std::vector<float> x(7 * 24), c1(7 * 120), c2(7 * 120);
    for (float& v : x) v = nd(g);
    for (int round = 0; round < 2; ++round) {
      if (round == 1) {
        for (float& v : P) v *= -0.5f;
        w.pack(mm, P.data(), 10, 24, 120);
        CHECK(w.find(10, 120) == all);
        CHECK(storage == (all->f32.empty() ? static_cast<const void*>(all->bf16.data())
                                           : static_cast<const void*>(all->f32.data())));
      }
      gemm_f32_packed(7, 1.f, x.data(), 24, 1, *all, false, nullptr, c1.data(), 120);
      gemm<float>(mm, 7, 120, 24, 1.f, x.data(), 24, 1, P.data() + 10, 1, 24, false, nullptr,
                  c2.data(), 120);
      CHECK(c1 == c2);
    }
    // W itself (dy W, a backward's input gradient) is packed apart from W^T, also in place.
    w.pack_w(mm, P.data(), 10, 24, 120);
    const PackedB* plain = w.find_w(10, 120);
    REQUIRE(plain);
    CHECK(plain != all);
    CHECK(w.find_w(10, 40) == nullptr);
    CHECK(w.find(10, 120) == all);
    std::vector<float> dy(7 * 120), d1(7 * 24), d2(7 * 24);
    for (float& v : dy) v = nd(g);
    for (int round = 0; round < 2; ++round) {
      if (round == 1) {
        for (float& v : P) v *= 3.f;
        w.pack_w(mm, P.data(), 10, 24, 120);
        CHECK(w.find_w(10, 120) == plain);
      }
      gemm_f32_packed(7, 1.f, dy.data(), 120, 1, *plain, false, nullptr, d1.data(), 24);
      gemm<float>(mm, 7, 24, 120, 1.f, dy.data(), 120, 1, P.data() + 10, 24, 1, false, nullptr,
                  d2.data(), 24);
      CHECK(d1 == d2);
    }
  }
}
