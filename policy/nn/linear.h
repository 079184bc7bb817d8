// Linear layer (torch.nn.Linear): y = x W^T + b. Forward and backward side by side. Both read W
// already packed when mm carries it (Model: packed once per change of the weights), the forward
// as W^T, the input gradient as W.
#pragma once
#include <type_traits>

#include "policy/kernels/gemm.h"
#include "policy/kernels/tensor.h"
#include "policy/nn/params.h"

namespace anymorph::policy {

// out [R, L.out] (row stride ldout) = in [R, L.in] (row stride ldin) W^T + b.   P: parameter
// buffer.
template <class T>
void linear_forward(Matmul mm, T* out, int ldout, const T* in, int ldin, const T* P,
                    const LinearLayout& L, int R) {
  if constexpr (std::is_same_v<T, float>) {
    if (const PackedB* w = mm.weights ? mm.weights->find(L.w, L.out) : nullptr) {
      gemm_f32_packed(R, 1.f, in, ldin, 1, *w, false, P + L.b, out, ldout);
      return;
    }
  }
  // B = W^T: element (k, n) is W[n, k]
  gemm<T>(mm.precision, R, L.out, L.in, T(1), in, ldin, 1, P + L.w, 1, L.in, false, P + L.b, out,
          ldout);
}
template <class T>
void linear_forward(Matmul mm, T* out, const T* in, const T* P, const LinearLayout& L, int R) {
  linear_forward(mm, out, L.out, in, L.in, P, L, R);
}

// Accumulates din [R, L.in] (row stride lddin) += dout W (or overwrites it: din_accumulate false,
// which spares the caller zeroing a fresh buffer), and, when dP is not null,
// dW [out, in] += dout^T x, db [out] += column sums of dout. din may be null (not needed).
// dout [R, L.out] has row stride lddout, x [R, L.in] row stride ldin.
template <class T>
void linear_backward(Matmul mm, T* din, int lddin, T* dP, const T* dout, int lddout, const T* in,
                     int ldin, const T* P, const LinearLayout& L, int R,
                     bool din_accumulate = true) {
  if (din) {  // din [R, in] (+)= dout [R, out] W [out, in]
    bool done = false;
    if constexpr (std::is_same_v<T, float>) {
      if (const PackedB* w = mm.weights ? mm.weights->find_w(L.w, L.out) : nullptr) {
        gemm_f32_packed(R, 1.f, dout, lddout, 1, *w, din_accumulate, nullptr, din, lddin);
        done = true;
      }
    }
    if (!done)
      gemm<T>(mm.precision, R, L.in, L.out, T(1), dout, lddout, 1, P + L.w, L.in, 1, din_accumulate,
              nullptr, din, lddin);
  }
  if (dP) {
    // dW [out, in] += dout^T [out, R] x [R, in]
    gemm<T>(mm.precision, L.out, L.in, R, T(1), dout, 1, lddout, in, ldin, 1, true, nullptr,
            dP + L.w, L.in);
    colsum_accumulate(dP + L.b, dout, R, L.out, lddout);
  }
}
template <class T>
void linear_backward(Matmul mm, T* din, T* dP, const T* dout, const T* in, const T* P,
                     const LinearLayout& L, int R, bool din_accumulate = true) {
  linear_backward(mm, din, L.in, dP, dout, L.out, in, L.in, P, L, R, din_accumulate);
}

}  // namespace anymorph::policy
