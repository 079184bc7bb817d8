// One matrix product for every layer: C [M, N] = alpha * A [M, K] B [K, N] (+ C, or + a bias row).
// Operands are strided views (element (i, j) of A at A[i * a_rs + j * a_cs]), so a transposed
// operand is the same call with the strides swapped: x W^T, dy W, dy^T x, q k^T, p^T dc.
//
// Why not Eigen's product: at our shapes (K = 64..256, weights of a few hundred KB) Eigen packs
// both operands on every call, zero-fills C before accumulating, and reaches ~55% of an AVX-512
// core. gemm_f32 packs only B (small: a weight matrix, or one head's keys; read in place when it
// is row-major and a whole number of vectors wide), reads A in place,
// keeps a 6 x 64 block of C in 24 registers, and writes C once. Inside a parallel region it runs
// on the calling thread (callers parallelise over batch slices and heads); called outside one
// (batch 1) it shares its column panels among the threads, which changes no bit. Without
// AVX-512 (ANYMORPH_NATIVE off, or an older CPU) and for double it falls back to Eigen, so the
// double-precision tests check the same call sites.
#pragma once
#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

namespace anymorph::policy {

// The reference implementation on Eigen (double, and float without AVX-512).
template <class T>
void gemm_eigen(int M, int N, int K, T alpha, const T* A, long a_rs, long a_cs, const T* B,
                long b_rs, long b_cs, bool accumulate, const T* bias, T* C, long ldc) {
  {
    using Mat = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    using Strided = Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>;
    Eigen::Map<const Mat, 0, Strided> a(A, M, K, Strided(a_rs, a_cs)),
        b(B, K, N, Strided(b_rs, b_cs));
    Eigen::Map<Mat, 0, Eigen::OuterStride<>> c(C, M, N, Eigen::OuterStride<>(ldc));
    if (!accumulate) {
      if (bias)
        c.rowwise() = Eigen::Map<const Eigen::Matrix<T, 1, Eigen::Dynamic>>(bias, N);
      else
        c.setZero();
    } else if (bias) {
      c.rowwise() += Eigen::Map<const Eigen::Matrix<T, 1, Eigen::Dynamic>>(bias, N);
    }
    if (K > 0) c.noalias() += alpha * (a * b);
  }
}

// How a float product may round its operands, with PyTorch's names
// (torch.set_float32_matmul_precision): `highest` multiplies in float; `medium` rounds both
// operands to bfloat16 (nearest even) and accumulates in float (AVX512-BF16 vdpbf16ps, twice the
// float kernel's rate), where this build and CPU have it, else computes as `highest`, as PyTorch
// does. Everything outside the products (softmax, norms, sums, the optimiser) stays float. Double
// products ignore it.
enum class MatmulPrecision { highest, medium };
const char* matmul_precision_name(MatmulPrecision p);  // "highest" / "medium"
// Parses "highest" / "medium"; throws std::invalid_argument naming the accepted values.
MatmulPrecision parse_matmul_precision(std::string_view name);
// Whether `medium` really uses bfloat16 here (compiled for AVX512-BF16).
constexpr bool bf16_matmul_available() {
#ifdef __AVX512BF16__
  return true;
#else
  return false;
#endif
}
// Whether float products run on our AVX-512 kernel here (else on Eigen, whose blocking, and so
// rounding, can depend on the number of rows a thread takes).
constexpr bool float_kernel_available() {
#ifdef __AVX512F__
  return true;
#else
  return false;
#endif
}
// Whether float products at p really run on bfloat16 operands here.
constexpr bool bf16_products(MatmulPrecision p) {
  return p == MatmulPrecision::medium && bf16_matmul_available();
}

// float: the AVX-512 kernel when compiled for it, else gemm_eigen. Deterministic: the summation
// order depends only on the shapes.
void gemm_f32(MatmulPrecision mm, int M, int N, int K, float alpha, const float* A, long a_rs,
              long a_cs, const float* B, long b_rs, long b_cs, bool accumulate, const float* bias,
              float* C, long ldc);

// B [K, N] packed once for products that reuse it (a layer's weights between two updates): the
// panels gemm_f32 would pack on every call, in its precision's format (float, or bf16 pairs at
// `medium`). A product on a PackedB gives the same bits as gemm_f32 on B itself.
struct PackedB {
  int K = 0, N = 0;
  MatmulPrecision precision = MatmulPrecision::highest;
  // highest: per block of k, per 64-column panel, kc rows of 64 floats (without AVX-512: B
  // row-major); medium with bf16: the same with pairs of k (uint32) in place of floats.
  std::vector<float, Eigen::aligned_allocator<float>> f32;
  std::vector<uint32_t, Eigen::aligned_allocator<uint32_t>> bf16;
};
// out = B [K, N] (element (k, n) at B[k * b_rs + n * b_cs]) packed for precision mm.
void pack_b(MatmulPrecision mm, PackedB& out, int K, int N, const float* B, long b_rs, long b_cs);
// C [M, B.N] = alpha A [M, B.K] B (+ C, or + bias), as gemm_f32 with B's precision.
void gemm_f32_packed(int M, float alpha, const float* A, long a_rs, long a_cs, const PackedB& B,
                     bool accumulate, const float* bias, float* C, long ldc);

// The packed weight matrices of one parameter buffer, each found by (offset of W in the buffer,
// rows of W used): the packed in-projection serves as q|k|v, as q alone and as k|v.
class PackedWeights {
 public:
  // Packs W [out, in] (row-major, at P + w) as the B = W^T of x W^T (the forward), into the
  // storage it had when packed before (a repack allocates nothing).
  void pack(MatmulPrecision mm, const float* P, std::size_t w, int in, int out);
  // Packs W itself as the B [out, in] of dy W (the input gradient), likewise.
  void pack_w(MatmulPrecision mm, const float* P, std::size_t w, int in, int out);
  const PackedB* find(std::size_t w, int out) const;    // W^T, or null
  const PackedB* find_w(std::size_t w, int out) const;  // W, or null

 private:
  using Entries = std::vector<std::pair<std::pair<std::size_t, int>, PackedB>>;
  Entries transposed_, plain_;
};

// What a layer's products need besides their operands: the precision, and the model's weights
// already packed for it (null: each product packs its own).
struct Matmul {
  MatmulPrecision precision = MatmulPrecision::highest;
  const PackedWeights* weights = nullptr;
  Matmul(MatmulPrecision p = MatmulPrecision::highest,  // NOLINT: a precision is a Matmul
         const PackedWeights* w = nullptr)
      : precision(p), weights(w) {}
};

// C [M, N] (row stride ldc) = alpha A B + (accumulate ? C : 0) + (bias ? bias[j] : 0).
template <class T>
void gemm(MatmulPrecision mm, int M, int N, int K, T alpha, const T* A, long a_rs, long a_cs,
          const T* B, long b_rs, long b_cs, bool accumulate, const T* bias, T* C, long ldc) {
  if constexpr (std::is_same_v<T, float>)
    gemm_f32(mm, M, N, K, alpha, A, a_rs, a_cs, B, b_rs, b_cs, accumulate, bias, C, ldc);
  else
    gemm_eigen(M, N, K, alpha, A, a_rs, a_cs, B, b_rs, b_cs, accumulate, bias, C, ldc);
}

}  // namespace anymorph::policy
