// The sinusoidal feature map phi of AnyMorph (ANYMORPH.md):
//   phi(x) = [cos(k_0 x), sin(k_0 x), ..., cos(k_{M/2-1} x), sin(k_{M/2-1} x)],
//   k_i = 0.1 * 10^(4 i / (M/2 - 1)).
#pragma once
#include <cmath>
#include <cstddef>
#include <stdexcept>
#include <string>

namespace anymorph::policy {

inline constexpr int kMaxPhiFeatures = 1024;  // M bound: the frequencies live on the stack

inline double phi_frequency(int i, int M) {
  return 0.1 * std::pow(10.0, 4.0 * i / (M / 2 - 1));
}
inline void phi_frequencies(double* k, int M) {
  if (M < 4 || M % 2 || M > kMaxPhiFeatures)
    throw std::invalid_argument("phi: M must be even and in [4, 1024], got " + std::to_string(M));
  for (int i = 0; i < M / 2; ++i) k[i] = phi_frequency(i, M);
}

// out [R, ldout] columns [0, M) = phi(x [R]). The argument k x is formed in double: at k = 1000 a
// float product would already be off by ~1e-4 rad.
template <class T>
void phi_forward(T* out, int ldout, const T* x, int R, int M) {
  double k[kMaxPhiFeatures / 2];
  phi_frequencies(k, M);
#pragma omp parallel for schedule(static) if (static_cast <long>(R) * M >= 65536)
  for (int r = 0; r < R; ++r) {
    T* o = out + static_cast<std::size_t>(r) * ldout;
    const double xr = static_cast<double>(x[r]);
    for (int i = 0; i < M / 2; ++i) {
      const double z = xr * k[i];
      o[2 * i] = static_cast<T>(std::cos(z));
      o[2 * i + 1] = static_cast<T>(std::sin(z));
    }
  }
}

// dx [R] += dphi . phi'(x), with phi' from the stored features f = phi(x) [R, ldf]:
// d cos(kx) = -k sin(kx), d sin(kx) = k cos(kx).
template <class T>
void phi_backward(T* dx, const T* dphi, int lddphi, const T* f, int ldf, int R, int M) {
  double kd[kMaxPhiFeatures / 2];
  phi_frequencies(kd, M);
#pragma omp parallel for schedule(static) if (static_cast <long>(R) * M >= 65536)
  for (int r = 0; r < R; ++r) {
    const T* d = dphi + static_cast<std::size_t>(r) * lddphi;
    const T* fr = f + static_cast<std::size_t>(r) * ldf;
    T acc = 0;
    for (int i = 0; i < M / 2; ++i) {
      const T k = static_cast<T>(kd[i]);
      acc += k * (d[2 * i + 1] * fr[2 * i] - d[2 * i] * fr[2 * i + 1]);
    }
    dx[r] += acc;
  }
}

}  // namespace anymorph::policy
