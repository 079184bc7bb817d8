// Row-major Eigen views over flat buffers: every activation and parameter in policy/ is a
// plain array, and these maps give the GEMMs and reductions without copies.
#pragma once
#include <Eigen/Core>
#include <algorithm>
#include <cstddef>
#include <vector>

namespace anymorph::policy {

// Activation and parameter storage, 64-byte aligned: Eigen's vectorised reductions peel to the
// first aligned element, so with arbitrary alignment the summation order (and the last bits of
// the result) would change from one allocation to the next.
template <class T>
using Buffer = std::vector<T, Eigen::aligned_allocator<T>>;

template <class T>
using Mat = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <class T>
using RowVec = Eigen::Matrix<T, 1, Eigen::Dynamic>;
template <class T>
using MatMap = Eigen::Map<Mat<T>>;
template <class T>
using CMatMap = Eigen::Map<const Mat<T>>;
// A column block of a wider row-major buffer (one head inside Q|K|V, a slice of a concat).
template <class T>
using SMatMap = Eigen::Map<Mat<T>, 0, Eigen::OuterStride<>>;
template <class T>
using CSMatMap = Eigen::Map<const Mat<T>, 0, Eigen::OuterStride<>>;
template <class T>
using RowVecMap = Eigen::Map<RowVec<T>>;
template <class T>
using CRowVecMap = Eigen::Map<const RowVec<T>>;

// acc[c] += sum_r X[r, c] for X [R, C] (row stride ld). Parallel over column blocks, so every
// column is summed serially in row order: the result does not depend on the thread count.
template <class T>
void colsum_accumulate(T* acc, const T* X, int R, int C, int ld) {
  constexpr int kBlock = 16;
  const int nblocks = (C + kBlock - 1) / kBlock;
#pragma omp parallel for schedule(static) if (static_cast <long>(R) * C > 32768)
  for (int blk = 0; blk < nblocks; ++blk) {
    const int c0 = blk * kBlock, c1 = std::min(C, c0 + kBlock);
    T part[kBlock] = {};
    for (int r = 0; r < R; ++r) {
      const T* row = X + static_cast<std::size_t>(r) * ld;
      for (int c = c0; c < c1; ++c) part[c - c0] += row[c];
    }
    for (int c = c0; c < c1; ++c) acc[c] += part[c - c0];
  }
}

}  // namespace anymorph::policy
