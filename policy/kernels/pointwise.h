// Elementwise functions over flat arrays. tanh runs Eigen's vectorised rational approximation
// (a few ulp) on whole packets, the tail padded into one more: std::tanh per element cost a
// quarter of a training run's time with SMP's critic, whose every layer ends in tanh, and one
// code path for every element keeps a value's result independent of where it sits in the array.
#pragma once
#include <Eigen/Core>
#include <algorithm>
#include <cstddef>

namespace anymorph::policy {

// y [n] = tanh(x [n]); y may alias x.
template <class T>
void tanh_array(T* y, const T* x, std::size_t n) {
  constexpr std::size_t kChunk = 64 / sizeof(T);  // one AVX-512 register
  using Chunk = Eigen::Array<T, kChunk, 1>;
  std::size_t i = 0;
  for (; i + kChunk <= n; i += kChunk)
    Eigen::Map<Chunk>(y + i) = Eigen::Map<const Chunk>(x + i).tanh();
  if (i < n) {
    Chunk tail = Chunk::Zero();
    std::copy(x + i, x + n, tail.data());
    tail = tail.tanh().eval();
    std::copy(tail.data(), tail.data() + (n - i), y + i);
  }
}

}  // namespace anymorph::policy
