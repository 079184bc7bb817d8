// Elementwise functions over flat arrays. tanh runs Eigen's vectorised rational approximation
// (a few ulp) on whole packets, the tail padded into one more: std::tanh per element cost a
// quarter of a training run's time with SMP's critic, whose every layer ends in tanh, and one
// code path for every element keeps a value's result independent of where it sits in the array.
// Near saturation the backward, 1 - y^2, is only as good as 1 - y. Eigen's approximation gets
// 1 - y wrong by up to 0.25% below |x| = 4 and 14% below 7, and returns exactly +-1 from 8 on,
// where the correctly rounded tanh stays below 1 up to 9.01. A unit there would get no gradient
// at all, while Adam, which rescales small gradients, could still move it. So from |x| = 4 on
// the packets take 1 - 2 / (exp(2|x|) + 1), whose 1 - y is as exact as a float near 1 allows.
#pragma once
#include <Eigen/Core>
#include <algorithm>
#include <cstddef>

namespace anymorph::policy {

namespace detail {
// y [K] (Eigen's tanh of x on entry) takes the exact form where |x| >= 4.
template <class Chunk>
void tanh_saturation(Eigen::Map<Chunk> y, const Chunk& x) {
  using T = typename Chunk::Scalar;
  const Chunk ax = x.abs();
  if ((ax >= T(4)).any())
    y = (ax >= T(4)).select(x.sign() * (T(1) - T(2) / ((T(2) * ax).exp() + T(1))), y);
}
}  // namespace detail

// y [n] = tanh(x [n]); y may alias x.
template <class T>
void tanh_array(T* y, const T* x, std::size_t n) {
  constexpr std::size_t kChunk = 64 / sizeof(T);  // one AVX-512 register
  using Chunk = Eigen::Array<T, kChunk, 1>;
  const auto packet = [](T* out, const T* in) {
    const Chunk x_in = Eigen::Map<const Chunk>(in);  // kept: out may alias in
    Eigen::Map<Chunk> y_out(out);
    y_out = Eigen::Map<const Chunk>(in).tanh();
    detail::tanh_saturation<Chunk>(y_out, x_in);
  };
  std::size_t i = 0;
  for (; i + kChunk <= n; i += kChunk) packet(y + i, x + i);
  if (i < n) {
    Chunk tail_x = Chunk::Zero(), tail_y;
    std::copy(x + i, x + n, tail_x.data());
    packet(tail_y.data(), tail_x.data());
    std::copy(tail_y.data(), tail_y.data() + (n - i), y + i);
  }
}

}  // namespace anymorph::policy
