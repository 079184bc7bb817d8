// The sinusoidal feature map phi of AnyMorph (docs/method.md, phi features):
//   phi(x) = [cos(k_0 x), sin(k_0 x), ..., cos(k_{M/2-1} x), sin(k_{M/2-1} x)],
//   k_i = 0.1 * 10^(4 i / (M/2 - 1))   (frequencies 0.1 ... 1000).
// A lower top frequency k_max spreads the M/2 frequencies over 0.1 ... k_max instead; the token
// critic uses it for its action features, whose derivative is the actor's only learning signal.
#pragma once
#include <cmath>
#include <cstddef>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "policy/kernels/tensor.h"

namespace anymorph::policy {

inline constexpr int kMaxPhiFeatures = 1024;  // M bound: the frequencies live on the stack

inline constexpr double kPhiMinFrequency = 0.1;
inline constexpr double kPhiMaxFrequency = 1000;  // the paper's top frequency

inline double phi_frequency(int i, int M, double k_max = kPhiMaxFrequency) {
  // The paper's decades are written as the literal 4 so that its frequencies keep their bits.
  const double decades = k_max == kPhiMaxFrequency ? 4.0 : std::log10(k_max / kPhiMinFrequency);
  return kPhiMinFrequency * std::pow(10.0, decades * i / (M / 2 - 1));
}
inline void phi_frequencies(double* k, int M, double k_max = kPhiMaxFrequency) {
  if (M < 4 || M % 2 || M > kMaxPhiFeatures)
    throw std::invalid_argument("phi: M must be even and in [4, 1024], got " + std::to_string(M));
  if (!(k_max > kPhiMinFrequency) || !std::isfinite(k_max))
    throw std::invalid_argument("phi: the top frequency must be finite and above 0.1, got " +
                                std::to_string(k_max));
  for (int i = 0; i < M / 2; ++i) k[i] = phi_frequency(i, M, k_max);
}

namespace detail {
// sin(y) for |y| <= pi/2: Taylor series to y^15 (truncation error < 1e-11), branch-free so the
// feature loop vectorises.
inline double sin_half_pi(double y) {
  const double y2 = y * y;
  double p = -1.0 / 1307674368000.0;  // -1/15!
  p = p * y2 + 1.0 / 6227020800.0;    //  1/13!
  p = p * y2 - 1.0 / 39916800.0;      // -1/11!
  p = p * y2 + 1.0 / 362880.0;        //  1/9!
  p = p * y2 - 1.0 / 5040.0;          // -1/7!
  p = p * y2 + 1.0 / 120.0;           //  1/5!
  p = p * y2 - 1.0 / 6.0;             // -1/3!
  return y + y * y2 * p;
}
}  // namespace detail

// One row of float features, o [2H] = (cos k_0 x, sin k_0 x, ...), as phi_forward's float path
// computes them, 8 frequencies at a time on AVX-512 (features.cpp; the compiler leaves the loop
// below scalar). Returns false (nothing written) without AVX-512.
bool phi_row_f32(float* o, double x, const double* k, int H);

// out [R, ldout] columns [0, M) = phi(x [R]). The argument k x is formed in double: at k = 1000 a
// float product would already be off by ~1e-4 rad. For float outputs the sine and cosine are then
// a reduction to [-pi, pi] and a polynomial (accurate to ~1e-11, far below float's rounding),
// much cheaper than libm's sincos per feature. Double outputs keep libm, so parity checks in
// double compare against std::sin/cos exactly.
template <class T>
void phi_forward(T* out, int ldout, const T* x, int R, int M, double k_max = kPhiMaxFrequency) {
  double k[kMaxPhiFeatures / 2];
  phi_frequencies(k, M, k_max);
  const int H = M / 2;
  parallel_for(R, static_cast<long>(R) * M >= 65536, [&](int r) {
    T* o = out + static_cast<std::size_t>(r) * ldout;
    const double xr = static_cast<double>(x[r]);
    if constexpr (std::is_same_v<T, float>) {
      if (phi_row_f32(o, xr, k, H)) return;
      constexpr double kPi = 3.141592653589793, kHalfPi = kPi / 2, kInvTwoPi = 0.5 / kPi;
      for (int i = 0; i < H; ++i) {
        double z = xr * k[i];
        z -= 2 * kPi * std::floor(z * kInvTwoPi + 0.5);  // [-pi, pi]
        const double ys = z > kHalfPi ? kPi - z : (z < -kHalfPi ? -kPi - z : z);
        o[2 * i] = static_cast<float>(detail::sin_half_pi(kHalfPi - std::abs(z)));
        o[2 * i + 1] = static_cast<float>(detail::sin_half_pi(ys));
      }
    } else {
      for (int i = 0; i < H; ++i) {
        const double z = xr * k[i];
        o[2 * i] = static_cast<T>(std::cos(z));
        o[2 * i + 1] = static_cast<T>(std::sin(z));
      }
    }
  });
}

// dx [R] += dphi . phi'(x), with phi' from the stored features f = phi(x) [R, ldf]:
// d cos(kx) = -k sin(kx), d sin(kx) = k cos(kx).
template <class T>
void phi_backward(T* dx, const T* dphi, int lddphi, const T* f, int ldf, int R, int M,
                  double k_max = kPhiMaxFrequency) {
  double kd[kMaxPhiFeatures / 2];
  phi_frequencies(kd, M, k_max);
  parallel_for(R, static_cast<long>(R) * M >= 65536, [&](int r) {
    const T* d = dphi + static_cast<std::size_t>(r) * lddphi;
    const T* fr = f + static_cast<std::size_t>(r) * ldf;
    T acc = 0;
    for (int i = 0; i < M / 2; ++i) {
      const T k = static_cast<T>(kd[i]);
      acc += k * (d[2 * i + 1] * fr[2 * i] - d[2 * i] * fr[2 * i + 1]);
    }
    dx[r] += acc;
  });
}

}  // namespace anymorph::policy
