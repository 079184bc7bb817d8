// policy/gemm.h: the float kernel (AVX-512 where compiled for it) against a double-accumulated
// reference on every operand layout the layers use, with row and column tails, K beyond one
// packed block, accumulation, bias and alpha; and the double path (Eigen) against the same.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <vector>

#include "policy/gemm.h"

using anymorph::policy::gemm;

namespace {

struct Shape {
  int M, N, K;
};

// C = alpha A B (+ C) (+ bias), all in double, A and B read through the same strides.
template <class T>
std::vector<double> reference(const Shape& s, double alpha, const std::vector<T>& A, long a_rs,
                              long a_cs, const std::vector<T>& B, long b_rs, long b_cs,
                              bool accumulate, const std::vector<T>* bias, const std::vector<T>& C0,
                              long ldc) {
  std::vector<double> C(C0.begin(), C0.end());
  for (int i = 0; i < s.M; ++i)
    for (int j = 0; j < s.N; ++j) {
      double acc = 0;
      for (int k = 0; k < s.K; ++k)
        acc += double(A[i * a_rs + k * a_cs]) * double(B[k * b_rs + j * b_cs]);
      double& c = C[i * ldc + j];
      c = alpha * acc + (accumulate ? c : 0.0) + (bias ? double((*bias)[j]) : 0.0);
    }
  return C;
}

template <class T>
void check_layouts(double tol) {
  std::mt19937_64 g(7);
  std::normal_distribution<double> nd;
  const Shape shapes[] = {{1, 1, 1},      {5, 3, 7},       {6, 64, 128}, {13, 65, 33},
                          {133, 133, 64}, {150, 200, 300}, {7, 17, 600}, {145, 48, 16}};
  for (const Shape& s : shapes)
    for (int at = 0; at < 2; ++at)
      for (int bt = 0; bt < 2; ++bt)
        for (int mode = 0; mode < 3; ++mode) {  // 0: overwrite, 1: accumulate, 2: bias + alpha
          // Operands live inside wider buffers (row strides past the used columns), as one head
          // inside q|k|v does.
          const long lda = (at ? s.M : s.K) + 3, ldb = (bt ? s.K : s.N) + 5, ldc = s.N + 2;
          std::vector<T> A((at ? s.K : s.M) * lda), B((bt ? s.N : s.K) * ldb),
              C(static_cast<std::size_t>(s.M) * ldc), bias(s.N);
          for (auto* v : {&A, &B, &C, &bias})
            for (T& x : *v) x = static_cast<T>(nd(g));
          const long a_rs = at ? 1 : lda, a_cs = at ? lda : 1;
          const long b_rs = bt ? 1 : ldb, b_cs = bt ? ldb : 1;
          const bool acc = mode == 1;
          const double alpha = mode == 2 ? 0.125 : 1.0;
          const std::vector<T>* bp = mode == 2 ? &bias : nullptr;
          const std::vector<double> want =
              reference(s, alpha, A, a_rs, a_cs, B, b_rs, b_cs, acc, bp, C, ldc);
          gemm<T>(s.M, s.N, s.K, static_cast<T>(alpha), A.data(), a_rs, a_cs, B.data(), b_rs, b_cs,
                  acc, bp ? bias.data() : nullptr, C.data(), ldc);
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
          INFO("M " << s.M << " N " << s.N << " K " << s.K << " A^T " << at << " B^T " << bt
                    << " mode " << mode);
          // The error of a K-term float sum grows like sqrt(K) eps.
          REQUIRE(worst < tol * std::sqrt(double(s.K)));
        }
}

}  // namespace

TEST_CASE("gemm in float matches a double reference on every layout, tail and mode") {
  check_layouts<float>(2e-6);
}

TEST_CASE("gemm in double matches the reference to rounding") {
  check_layouts<double>(1e-14);
}

TEST_CASE("gemm with K = 0 gives the bias or leaves C, and an empty C is not touched") {
  std::vector<float> C = {1, 2, 3, 4}, bias = {10, 20};
  gemm<float>(2, 2, 0, 1.f, nullptr, 0, 0, nullptr, 0, 0, true, bias.data(), C.data(), 2);
  CHECK(C == std::vector<float>{11, 22, 13, 24});
  gemm<float>(2, 2, 0, 1.f, nullptr, 0, 0, nullptr, 0, 0, false, nullptr, C.data(), 2);
  CHECK(C == std::vector<float>{0, 0, 0, 0});
  gemm<float>(0, 2, 3, 1.f, nullptr, 0, 0, nullptr, 0, 0, false, nullptr, nullptr, 2);
}

TEST_CASE("gemm results do not depend on what the scratch held before") {
  // The packed-B scratch is reused across calls; a small product after a large one must give
  // bit-identical results to the same product run first.
  std::mt19937_64 g(3);
  std::normal_distribution<float> nd;
  std::vector<float> A(40 * 70), B(70 * 90), big(300 * 300), C1(40 * 90), C2(40 * 90);
  for (auto* v : {&A, &B, &big})
    for (float& x : *v) x = nd(g);
  gemm<float>(40, 90, 70, 1.f, A.data(), 70, 1, B.data(), 90, 1, false, nullptr, C1.data(), 90);
  std::vector<float> Cbig(300 * 300);
  gemm<float>(300, 300, 300, 1.f, big.data(), 300, 1, big.data(), 1, 300, false, nullptr,
              Cbig.data(), 300);
  gemm<float>(40, 90, 70, 1.f, A.data(), 70, 1, B.data(), 90, 1, false, nullptr, C2.data(), 90);
  CHECK(C1 == C2);
}
