// Linear layer (torch.nn.Linear): y = x W^T + b. Forward and backward side by side.
#pragma once
#include "policy/params.h"
#include "policy/tensor.h"

namespace anymorph::policy {

// out [R, L.out] = in [R, L.in] (row stride ldin) W^T + b.   P: parameter buffer.
template <class T>
void linear_forward(T* out, const T* in, int ldin, const T* P, const LinearLayout& L, int R) {
  MatMap<T> y(out, R, L.out);
  CSMatMap<T> x(in, R, L.in, Eigen::OuterStride<>(ldin));
  CMatMap<T> w(P + L.w, L.out, L.in);
  y.rowwise() = CRowVecMap<T>(P + L.b, L.out);
  y.noalias() += x * w.transpose();
}
template <class T>
void linear_forward(T* out, const T* in, const T* P, const LinearLayout& L, int R) {
  linear_forward(out, in, L.in, P, L, R);
}

// Accumulates din [R, L.in] (row stride lddin) += dout W, and, when dP is not null,
// dW [out, in] += dout^T x, db [out] += column sums of dout. din may be null (not needed).
template <class T>
void linear_backward(T* din, int lddin, T* dP, const T* dout, const T* in, int ldin, const T* P,
                     const LinearLayout& L, int R) {
  CMatMap<T> dy(dout, R, L.out);
  if (din) {
    SMatMap<T> dx(din, R, L.in, Eigen::OuterStride<>(lddin));
    dx.noalias() += dy * CMatMap<T>(P + L.w, L.out, L.in);
  }
  if (dP) {
    MatMap<T>(dP + L.w, L.out, L.in).noalias() +=
        dy.transpose() * CSMatMap<T>(in, R, L.in, Eigen::OuterStride<>(ldin));
    colsum_accumulate(dP + L.b, dout, R, L.out, L.out);
  }
}
template <class T>
void linear_backward(T* din, T* dP, const T* dout, const T* in, const T* P, const LinearLayout& L,
                     int R) {
  linear_backward(din, L.in, dP, dout, in, L.in, P, L, R);
}

}  // namespace anymorph::policy
