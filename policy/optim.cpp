#include "policy/optim.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include "policy/tensor.h"

namespace anymorph::policy {

template <class T>
void Adam<T>::step(std::span<const ParamRef<T>> group) {
  std::size_t total = 0;
  for (const auto& g : group) {
    if (g.params.size() != g.grads.size())
      throw std::invalid_argument("Adam: params and grads differ in size");
    total += g.params.size();
  }
  if (total != m_.size())
    throw std::invalid_argument("Adam: group has " + std::to_string(total) +
                                " parameters, the optimiser was built for " +
                                std::to_string(m_.size()));
  ++t_;
  // Scalars as PyTorch forms them: Python doubles, cast to T where they meet a tensor.
  const double bc1 = 1.0 - std::pow(cfg_.beta1, static_cast<double>(t_));
  const double bc2 = 1.0 - std::pow(cfg_.beta2, static_cast<double>(t_));
  const T step_size = static_cast<T>(cfg_.lr / bc1);
  const T bc2_sqrt = static_cast<T>(std::sqrt(bc2));
  const T b1 = static_cast<T>(cfg_.beta1), b2 = static_cast<T>(cfg_.beta2);
  const T a1 = static_cast<T>(1.0 - cfg_.beta1), a2 = static_cast<T>(1.0 - cfg_.beta2);
  const T eps = static_cast<T>(cfg_.eps), wd = static_cast<T>(cfg_.weight_decay);
  std::size_t off = 0;
  for (const auto& g : group) {
    T* p = g.params.data();
    const T* gr = g.grads.data();
    T* m = m_.data() + off;
    T* v = v_.data() + off;
    const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(g.params.size());
    parallel_for(n, n >= 65536, [&](std::ptrdiff_t i) {
      T grad = gr[i];
      if (wd != T(0)) grad = grad + wd * p[i];
      m[i] = m[i] * b1 + a1 * grad;
      v[i] = v[i] * b2 + a2 * grad * grad;
      const T denom = std::sqrt(v[i]) / bc2_sqrt + eps;
      p[i] = p[i] + (-step_size) * m[i] / denom;
    });
    off += g.params.size();
  }
}

template <class T>
double clip_grad_norm(std::span<const std::span<T>> grads, double max_norm) {
  double ss = 0;
  for (const auto& g : grads)
    for (T x : g) ss += static_cast<double>(x) * static_cast<double>(x);
  const double total = std::sqrt(ss);
  const double coef = max_norm / (total + 1e-6);
  if (coef < 1.0) {
    const T c = static_cast<T>(coef);
    for (const auto& g : grads)
      for (T& x : g) x *= c;
  }
  return total;
}
template <class T>
double clip_grad_norm(std::initializer_list<std::span<T>> grads, double max_norm) {
  return clip_grad_norm(std::span<const std::span<T>>(grads.begin(), grads.size()), max_norm);
}

template <class T>
void polyak_update(std::span<T> target, std::span<const T> source, double tau) {
  if (target.size() != source.size())
    throw std::invalid_argument("polyak_update: target and source differ in size");
  const T keep = static_cast<T>(1.0 - tau), take = static_cast<T>(tau);
  const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(target.size());
  T* t = target.data();
  const T* s = source.data();
  parallel_for(n, n >= 65536, [&](std::ptrdiff_t i) { t[i] = t[i] * keep + take * s[i]; });
}

template class Adam<float>;
template class Adam<double>;
template double clip_grad_norm<float>(std::span<const std::span<float>>, double);
template double clip_grad_norm<double>(std::span<const std::span<double>>, double);
template double clip_grad_norm<float>(std::initializer_list<std::span<float>>, double);
template double clip_grad_norm<double>(std::initializer_list<std::span<double>>, double);
template void polyak_update<float>(std::span<float>, std::span<const float>, double);
template void polyak_update<double>(std::span<double>, std::span<const double>, double);

}  // namespace anymorph::policy
