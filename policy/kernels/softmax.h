// Row-wise softmax, the attention weights' normalisation. Float runs an AVX-512 exp (a Cephes-style
// polynomial with vscalefps) where compiled for it: at head dimension 16 the softmax of the
// 133 x 133 scores costs as much as the products around it, and Eigen's exp leaves each row's
// tail to scalar expf.
#pragma once
#include <Eigen/Core>
#include <cstddef>
#include <type_traits>

namespace anymorph::policy {

// Reference: x [R, C] in place over plain array maps (Eigen vectorises the full packets).
template <class T>
void softmax_rows_eigen(T* x, int R, int C) {
  for (int i = 0; i < R; ++i) {
    Eigen::Map<Eigen::Array<T, Eigen::Dynamic, 1>> row(x + static_cast<std::size_t>(i) * C, C);
    const T m = row.maxCoeff();
    row = (row - m).exp();
    row /= row.sum();
  }
}

void softmax_rows_f32(float* x, int R, int C);

template <class T>
void softmax_rows(T* x, int R, int C) {
  if constexpr (std::is_same_v<T, float>)
    softmax_rows_f32(x, R, C);
  else
    softmax_rows_eigen(x, R, C);
}

}  // namespace anymorph::policy
