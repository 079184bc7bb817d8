#include "policy/kernels/avx512.h"  // first: see there

#include "policy/nn/optim.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "policy/kernels/tensor.h"

namespace anymorph::policy {

namespace {
// The unit of work the threads share, fixed so that sums over chunks do not depend on the thread
// count: 16384 floats is 64 KB of each buffer.
constexpr std::ptrdiff_t kChunk = 16384;
std::ptrdiff_t chunks(std::ptrdiff_t n) {
  return (n + kChunk - 1) / kChunk;
}

template <class T>
struct AdamScalars {
  T step_size, bc2_sqrt, b1, b2, a1, a2, eps, wd;
};

// One element of Adam's update, in the order of PyTorch's single-tensor step.
template <class T>
inline void adam_element(T& p, T grad, T& m, T& v, const AdamScalars<T>& s) {
  if (s.wd != T(0)) grad = grad + s.wd * p;
  m = m * s.b1 + s.a1 * grad;
  v = v * s.b2 + s.a2 * grad * grad;
  const T denom = std::sqrt(v) / s.bc2_sqrt + s.eps;
  p = p + (-s.step_size) * m / denom;
}

// Adam over [0, n) of one buffer. The compiler leaves the loop above scalar (std::sqrt's errno
// path, scalars reloaded behind possible aliasing). The float path does the same operations 16
// lanes at a time, fused where GCC fuses the scalar loop's (b1 m + (a1 g), b2 v + ((a2 g) g),
// wd p + g), so it gives the scalar loop's bits; the division and the square root round exactly
// in either.
template <class T>
void adam_range(T* p, const T* g, T* m, T* v, std::ptrdiff_t n, const AdamScalars<T>& s) {
  std::ptrdiff_t i = 0;
#ifdef __AVX512F__
  if constexpr (std::is_same_v<T, float>) {
    const __m512 b1 = _mm512_set1_ps(s.b1), b2 = _mm512_set1_ps(s.b2), a1 = _mm512_set1_ps(s.a1),
                 a2 = _mm512_set1_ps(s.a2), eps = _mm512_set1_ps(s.eps),
                 bc2 = _mm512_set1_ps(s.bc2_sqrt), neg_step = _mm512_set1_ps(-s.step_size),
                 wd = _mm512_set1_ps(s.wd);
    const bool decay = s.wd != 0.f;
    for (; i < n; i += 16) {
      const __mmask16 k = n - i >= 16 ? __mmask16(0xFFFF) : simd::tail_mask(int(n - i));
      const __m512 pv = _mm512_maskz_loadu_ps(k, p + i);
      __m512 gr = _mm512_maskz_loadu_ps(k, g + i);
      if (decay) gr = _mm512_fmadd_ps(wd, pv, gr);
      const __m512 mv = _mm512_fmadd_ps(b1, _mm512_maskz_loadu_ps(k, m + i), _mm512_mul_ps(a1, gr));
      const __m512 vv = _mm512_fmadd_ps(b2, _mm512_maskz_loadu_ps(k, v + i),
                                        _mm512_mul_ps(_mm512_mul_ps(a2, gr), gr));
      const __m512 denom = _mm512_add_ps(_mm512_div_ps(_mm512_sqrt_ps(vv), bc2), eps);
      _mm512_mask_storeu_ps(m + i, k, mv);
      _mm512_mask_storeu_ps(v + i, k, vv);
      _mm512_mask_storeu_ps(p + i, k,
                            _mm512_add_ps(_mm512_div_ps(_mm512_mul_ps(neg_step, mv), denom), pv));
    }
    return;
  }
#endif
  for (; i < n; ++i) adam_element(p[i], g[i], m[i], v[i], s);
}

// sum of x^2 over [0, n), in double.
template <class T>
double sum_squares(const T* x, std::ptrdiff_t n) {
  std::ptrdiff_t i = 0;
  double ss = 0;
#ifdef __AVX512F__
  if constexpr (std::is_same_v<T, float>) {
    // 8 double lanes, two accumulators: a fixed order, so the same sum every call
    __m512d acc0 = _mm512_setzero_pd(), acc1 = _mm512_setzero_pd();
    for (; i + 16 <= n; i += 16) {
      const __m512 v = _mm512_loadu_ps(x + i);
      const __m512d lo = _mm512_cvtps_pd(_mm512_castps512_ps256(v));
      const __m512d hi =
          _mm512_cvtps_pd(_mm256_castpd_ps(_mm512_extractf64x4_pd(_mm512_castps_pd(v), 1)));
      acc0 = _mm512_fmadd_pd(lo, lo, acc0);
      acc1 = _mm512_fmadd_pd(hi, hi, acc1);
    }
    ss = _mm512_reduce_add_pd(_mm512_add_pd(acc0, acc1));
  }
#endif
  for (; i < n; ++i) ss += static_cast<double>(x[i]) * static_cast<double>(x[i]);
  return ss;
}
}  // namespace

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
  const AdamScalars<T> s{static_cast<T>(cfg_.lr / bc1),    static_cast<T>(std::sqrt(bc2)),
                         static_cast<T>(cfg_.beta1),       static_cast<T>(cfg_.beta2),
                         static_cast<T>(1.0 - cfg_.beta1), static_cast<T>(1.0 - cfg_.beta2),
                         static_cast<T>(cfg_.eps),         static_cast<T>(cfg_.weight_decay)};
  std::size_t off = 0;
  for (const auto& g : group) {
    T* p = g.params.data();
    const T* gr = g.grads.data();
    T* m = m_.data() + off;
    T* v = v_.data() + off;
    const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(g.params.size());
    parallel_for(chunks(n), n >= 4 * kChunk, [&](std::ptrdiff_t c) {
      const std::ptrdiff_t i = c * kChunk, len = std::min(kChunk, n - i);
      adam_range(p + i, gr + i, m + i, v + i, len, s);
    });
    off += g.params.size();
  }
}

// The sum of squares is taken per chunk of each buffer (threads share the chunks) and the chunks'
// sums added in order: the total does not depend on the thread count, and the chunks' chains of
// additions run side by side instead of one serial chain over every element.
template <class T>
double clip_grad_norm(std::span<const std::span<T>> grads, double max_norm) {
  // per-thread scratch for the chunks' sums, grown once (a cache, not state)
  thread_local std::vector<double> part;
  std::size_t total_chunks = 0;
  for (const auto& g : grads) total_chunks += chunks(static_cast<std::ptrdiff_t>(g.size()));
  if (part.size() < total_chunks) part.resize(total_chunks);
  std::size_t first = 0;
  for (const auto& g : grads) {
    const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(g.size());
    double* out = part.data() + first;
    parallel_for(chunks(n), n >= 4 * kChunk, [&](std::ptrdiff_t c) {
      const std::ptrdiff_t i = c * kChunk;
      out[c] = sum_squares(g.data() + i, std::min(kChunk, n - i));
    });
    first += static_cast<std::size_t>(chunks(n));
  }
  double ss = 0;
  for (std::size_t c = 0; c < total_chunks; ++c) ss += part[c];
  const double total = std::sqrt(ss);
  const double coef = max_norm / (total + 1e-6);
  if (coef < 1.0) {
    const T k = static_cast<T>(coef);
    for (const auto& g : grads) {
      const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(g.size());
      T* x = g.data();
      parallel_for(chunks(n), n >= 4 * kChunk, [&](std::ptrdiff_t c) {
        const std::ptrdiff_t i = c * kChunk, end = std::min(n, i + kChunk);
        for (std::ptrdiff_t j = i; j < end; ++j) x[j] *= k;
      });
    }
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
