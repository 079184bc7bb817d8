// How a pass is shared among threads. A batch cut into one slice per thread, for every model
// family: each slice runs the whole network with single-threaded products, and the slices'
// parameter gradients are summed in slice order, so results are reproducible for a thread count.
// A batch too small to slice (the AnyMorph model's forward at batch 1): a Team shares the one
// pass by rows and heads.
#pragma once
#include <omp.h>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <thread>
#include <vector>

#include "policy/tensor.h"

namespace anymorph::policy {

// A barrier for a Team's threads that spins (pausing, then yielding) instead of sleeping:
// libgomp's barrier makes a futex system call at every release, which on this kind of virtual
// machine costs more than the work between two syncs of a batch-1 forward.
class SpinBarrier {
  static void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
    _mm_pause();  // lets the core's other hardware thread run while this one waits
#endif
  }

 public:
  void init(int n) {
    n_ = n;
  }
  void wait() {
    const unsigned gen = gen_.load(std::memory_order_acquire);
    if (count_.fetch_add(1, std::memory_order_acq_rel) == n_ - 1) {
      count_.store(0, std::memory_order_relaxed);
      gen_.store(gen + 1, std::memory_order_release);
      return;
    }
    for (int spins = 0; gen_.load(std::memory_order_acquire) == gen; ++spins) {
      if (spins < 8192)
        cpu_relax();
      else
        std::this_thread::yield();  // more threads than cores: let the others run
    }
  }

 private:
  int n_ = 1;
  std::atomic<int> count_{0};
  std::atomic<unsigned> gen_{0};
};

// The threads of one parallel region sharing a single pass (a batch too small to slice: one
// sample). In each row-wise step (products, norms, activations) thread t of nt takes tokens
// [lo(N), hi(N)) of every sample, and in attention its share of the (sample, head) pairs; sync()
// waits for the team before a step reads what other threads wrote (attention reads every key
// and value, the out-projection every head of its rows). A row's result does not depend on
// which thread computes it, nor on the rows beside it, so a team gives the same bits as one
// thread. The default Team is one thread: the whole pass.
struct Team {
  int t = 0, nt = 1;
  SpinBarrier* barrier = nullptr;  // shared by the team; null for a team of one
  int lo(int N) const { return static_cast<int>(static_cast<long>(N) * t / nt); }
  int hi(int N) const { return static_cast<int>(static_cast<long>(N) * (t + 1) / nt); }
  // f(first row, rows) over this thread's rows of B samples of N tokens (one call for a team of
  // one).
  template <class F>
  void rows(int B, int N, F&& f) const {
    if (nt == 1) {
      f(std::size_t{0}, B * N);
      return;
    }
    const int a = lo(N), n = hi(N) - a;
    if (n > 0)
      for (int b = 0; b < B; ++b) f(static_cast<std::size_t>(b) * N + a, n);
  }
  void sync() const {
    if (nt > 1) barrier->wait();
  }
};

template <class T>
struct BatchSlices {
  std::vector<int> begin;         // [slices + 1] first sample of each slice, then the batch size
  std::vector<Buffer<T>> dparts;  // [slices - 1] parameter gradients of slices 1..

  int count() const { return static_cast<int>(begin.size()) - 1; }

  // One slice per thread with at least two samples each, outside any parallel region; else one
  // (the threads then share each product's columns instead: gemm_f32).
  void plan(int batch) {
    const int threads = omp_in_parallel() ? 1 : omp_get_max_threads();
    const int slices = batch >= 2 * threads ? threads : 1;
    begin.resize(slices + 1);
    for (int c = 0; c <= slices; ++c)
      begin[c] = static_cast<int>(static_cast<long>(batch) * c / slices);
  }

  // f(c, b0, n) for every slice c (samples [b0, b0 + n)), one thread per slice. f must not throw.
  template <class F>
  void run(F&& f) const {
    const int slices = count();
    if (slices == 1) {
      f(0, 0, begin[1]);
      return;
    }
#pragma omp parallel for schedule(static, 1) num_threads(slices)
    for (int c = 0; c < slices; ++c) f(c, begin[c], begin[c + 1] - begin[c]);
  }

  // The backward over the slices: f(c, b0, dP_c), where slice 0 accumulates into dP itself and
  // the others into zeroed buffers of n_params, added to dP afterwards in slice order. A null
  // dP (no parameter gradients wanted) stays null for every slice.
  template <class F>
  void run_backward(T* dP, std::size_t n_params, F&& f) {
    const int slices = count();
    const bool split = dP && slices > 1;
    if (split) {
      dparts.resize(slices - 1);
      for (auto& g : dparts) {
        g.resize(n_params);
        std::fill(g.begin(), g.end(), T(0));
      }
    }
    run([&](int c, int b0, int) { f(c, b0, split && c > 0 ? dparts[c - 1].data() : dP); });
    if (!split) return;
    const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(n_params);
#pragma omp parallel for schedule(static)
    for (std::ptrdiff_t i = 0; i < n; ++i)
      for (int c = 0; c + 1 < slices; ++c) dP[i] += dparts[c][i];
  }
};

}  // namespace anymorph::policy
