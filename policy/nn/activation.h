// Pointwise activations: ReLU (feed-forward) and tanh (actor output, SMP's layers).
#pragma once
#include <cmath>
#include <cstddef>

#include "policy/kernels/pointwise.h"
#include "policy/kernels/tensor.h"

namespace anymorph::policy {

// x [n] = max(x, 0) in place; the output alone is enough for the backward.
template <class T>
void relu_forward(T* x, std::size_t n) {
  parallel_for(n, n >= 65536, [&](std::size_t i) { x[i] = x[i] > T(0) ? x[i] : T(0); });
}
// dx [n] (in place, the gradient w.r.t. the output on entry) *= 1[y > 0].
template <class T>
void relu_backward(T* dx, const T* y, std::size_t n) {
  parallel_for(n, n >= 65536, [&](std::size_t i) { dx[i] = y[i] > T(0) ? dx[i] : T(0); });
}

// y [n] = tanh(x [n]); y may alias x.
template <class T>
void tanh_forward(T* y, const T* x, std::size_t n) {
  tanh_array(y, x, n);
}
// dx [n] += dy * (1 - y^2).
template <class T>
void tanh_backward(T* dx, const T* dy, const T* y, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i) dx[i] += dy[i] * (T(1) - y[i] * y[i]);
}

}  // namespace anymorph::policy
