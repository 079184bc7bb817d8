// Flat, aligned storage for every activation and parameter in policy/, the one reduction the
// layers share, and a prefetch of a stored buffer into L2. Products over these buffers go
// through gemm.h (whose packing prefetches a few rows ahead into L1 on its own).
#pragma once
#include <omp.h>

#include <Eigen/Core>
#include <algorithm>
#include <cstddef>
#include <limits>
#include <type_traits>
#include <utility>
#include <vector>

namespace anymorph::policy {

// Activation and parameter storage, 64-byte aligned: Eigen's vectorised reductions peel to the
// first aligned element, so with arbitrary alignment the summation order (and the last bits of
// the result) would change from one allocation to the next.
//
// Growing a buffer does not zero the new elements: a workspace serves bodies with different
// numbers of sensors in turn, and value-initialising every regrowth was a memset of the whole
// activation set per update. Every buffer is written before it is read (zero_resize where a
// sum starts from zero); sanitizer builds fill new elements with NaN so that a read before the
// first write shows up in the tests.
template <class T>
struct BufferAllocator : Eigen::aligned_allocator<T> {
  template <class U>
  struct rebind {
    using other = BufferAllocator<U>;
  };
  BufferAllocator() = default;
  template <class U>
  BufferAllocator(const BufferAllocator<U>&) noexcept {}
  template <class U>
  void construct(U* p) noexcept {
#ifdef ANYMORPH_POISON_BUFFERS
    if constexpr (std::is_floating_point_v<U>)
      ::new (static_cast<void*>(p)) U(std::numeric_limits<U>::quiet_NaN());
    else
      ::new (static_cast<void*>(p)) U;
#else
    ::new (static_cast<void*>(p)) U;
#endif
  }
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};
template <class T, class U>
bool operator==(const BufferAllocator<T>&, const BufferAllocator<U>&) noexcept {
  return true;
}
template <class T>
using Buffer = std::vector<T, BufferAllocator<T>>;

// Asks for the n elements at p to be brought into L2 (no wait): for a stored activation that a
// product will read across its rows (a transposed operand, one line per element of a column),
// which on a cold operand waits on memory at every line.
template <class T>
void prefetch_to_l2(const T* p, std::size_t n) {
  const char* c = reinterpret_cast<const char*>(p);
  for (std::size_t i = 0; i < n * sizeof(T); i += 64) __builtin_prefetch(c + i, 0, 2);
}

// f(i) for i in [0, n), shared by the threads (static schedule) when worth_it and the caller is
// not already in a parallel region (where a nested region would run on one thread anyway), else a
// plain loop. Not `#pragma omp parallel for if (...)`: libgomp opens a region even when the
// condition is false, and every region ends with a futex system call, which costs more than
// the row-wise steps of a batch-1 forward.
template <class I>
bool shares_loop(I n, bool worth_it) {  // whether parallel_for(n, worth_it, f) uses the threads
  return worth_it && n > 1 && !omp_in_parallel() && omp_get_max_threads() > 1;
}
template <class I, class F>
void parallel_for(I n, bool worth_it, F&& f) {
  if (shares_loop(n, worth_it)) {
#pragma omp parallel for schedule(static)
    for (I i = 0; i < n; ++i) f(i);
    return;
  }
  for (I i = 0; i < n; ++i) f(i);
}

// acc[c] += sum_r X[r, c] for X [R, C] (row stride ld). Parallel over column blocks, so every
// column is summed serially in row order: the result does not depend on the thread count.
template <class T>
void colsum_accumulate(T* acc, const T* X, int R, int C, int ld) {
  // Row by row over a block of columns (X is read in order, once), each column's sum still taken
  // over the rows in order: the result does not depend on the blocking or the thread count.
  constexpr int kBlock = 256;
  const int nblocks = (C + kBlock - 1) / kBlock;
  parallel_for(nblocks, static_cast<long>(R) * C > 32768 && nblocks > 1, [&](int blk) {
    const int c0 = blk * kBlock, w = std::min(C, c0 + kBlock) - c0;
    T part[kBlock] = {};
    for (int r = 0; r < R; ++r) {
      const T* row = X + static_cast<std::size_t>(r) * ld + c0;
#pragma omp simd
      for (int c = 0; c < w; ++c) part[c] += row[c];
    }
    for (int c = 0; c < w; ++c) acc[c0 + c] += part[c];
  });
}

}  // namespace anymorph::policy
