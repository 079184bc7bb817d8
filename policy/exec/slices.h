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
#include <chrono>
#include <cmath>
#include <cstddef>
#include <span>
#include <thread>
#include <utility>
#include <vector>

#include "policy/kernels/tensor.h"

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
  // n threads; waited (nullable, [n]) accumulates the seconds each thread waits.
  void init(int n, double* waited = nullptr) {
    n_ = n;
    waited_ = waited;
  }
  // Thread t of the team waits for the others.
  void wait(int t) {
    const unsigned gen = gen_.load(std::memory_order_acquire);
    if (count_.fetch_add(1, std::memory_order_acq_rel) == n_ - 1) {
      count_.store(0, std::memory_order_relaxed);
      released_ = std::chrono::steady_clock::now();  // ordered before the next release by gen_
      gen_.store(gen + 1, std::memory_order_release);
      return;
    }
    const auto start = std::chrono::steady_clock::now();
    for (int spins = 0; gen_.load(std::memory_order_acquire) == gen; ++spins) {
      if (spins < 8192)
        cpu_relax();
      else
        std::this_thread::yield();  // more threads than cores: let the others run
    }
    if (waited_)
      waited_[t] += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  // When the latest wait released the team (the epoch before any): read once the team is done.
  std::chrono::steady_clock::time_point released() const {
    return released_;
  }

 private:
  int n_ = 1;
  double* waited_ = nullptr;  // [n] each written by its own thread
  std::chrono::steady_clock::time_point released_{};
  std::atomic<int> count_{0};
  std::atomic<unsigned> gen_{0};
};

// The threads of one parallel region sharing a single pass (a batch too small to slice: one
// sample). In each row-wise step (products, norms, activations, a self-attention's queries)
// thread t of nt takes tokens [row_lo(N), row_hi(N)) of every sample, and in a projected
// cross-attention its share of the (sample, head) pairs; sync() waits for the team before a step
// reads what other threads wrote (every query reads every key and value). A row's result does
// not depend on which thread computes it, nor on the rows beside it, so a team gives the same
// bits as one thread, whatever the cuts. The default Team is one thread: the whole pass.
struct Team {
  int t = 0, nt = 1;
  SpinBarrier* barrier = nullptr;  // shared by the team; null for a team of one
  // [nt + 1] where each thread's rows begin, as fractions of N from 0 to 1 (null: equal shares).
  // Fixed for a pass: every row-wise step must give a thread the same rows.
  const double* cuts = nullptr;
  // Whether the decoder is shared like the rest or run by thread 0 alone (a decoder of too few
  // rows to cut well: StageChoice); thread 0 stamps *decoder_start as it begins it (nullable).
  bool share_decoder = true;
  std::chrono::steady_clock::time_point* decoder_start = nullptr;
  // An equal share of n tasks (attention's (sample, head) pairs).
  int lo(int n) const { return static_cast<int>(static_cast<long>(n) * t / nt); }
  int hi(int n) const { return static_cast<int>(static_cast<long>(n) * (t + 1) / nt); }
  // This thread's tokens [row_lo(N), row_hi(N)) of each sample.
  int row_lo(int N) const { return cuts ? cut(N, t) : lo(N); }
  int row_hi(int N) const { return cuts ? cut(N, t + 1) : hi(N); }
  // f(first row, rows) over this thread's rows of B samples of N tokens (one call for a team of
  // one).
  template <class F>
  void rows(int B, int N, F&& f) const {
    if (nt == 1) {
      f(std::size_t{0}, B * N);
      return;
    }
    const int a = row_lo(N), n = row_hi(N) - a;
    if (n > 0)
      for (int b = 0; b < B; ++b) f(static_cast<std::size_t>(b) * N + a, n);
  }
  void sync() const {
    if (nt > 1) barrier->wait(t);
  }

 private:
  int cut(int N, int i) const { return i == nt ? N : static_cast<int>(std::lround(cuts[i] * N)); }
};

// Where a team's threads split the rows of a pass, adapted from pass to pass: on a shared
// machine one core can run a third slower than the other for seconds at a time, and with equal
// shares the faster one waits at every sync. After each pass the shares move towards the
// threads' measured rates (rows per second of work, waits excluded). On our kernels any split
// gives the same bits (a row's result does not depend on which thread computes it), so Model
// adapts the cuts only there.
class TeamSplit {
 public:
  // The cuts for a team of nt (equal shares at first, or when nt changes); zeroes waits().
  const double* cuts(int nt) {
    if (static_cast<int>(share_.size()) != nt) share_.assign(nt, 1.0 / nt);
    waits_.assign(nt, 0.0);
    cuts_.resize(nt + 1);
    cuts_[0] = 0.0;
    for (int i = 0; i < nt; ++i) cuts_[i + 1] = cuts_[i] + share_[i];
    return cuts_.data();
  }
  // [nt] of the latest cuts(nt): for the pass's SpinBarrier to add each thread's waits to.
  double* waits() { return waits_.data(); }
  std::span<const double> waited() const { return waits_; }
  // Each thread's share of the rows (summing to 1); set_shares fixes them until the next pass.
  std::span<const double> shares() const { return share_; }
  void set_shares(std::vector<double> s) { share_ = std::move(s); }
  // After a pass of `seconds` on the cuts of cuts(nt), in which thread i waited waited[i] seconds
  // (waited()). Allocates nothing.
  void update(std::span<const double> waited, double seconds) {
    const int nt = static_cast<int>(share_.size());
    if (nt < 2 || static_cast<int>(waited.size()) != nt || !(seconds > 0)) return;
    // thread i's rate: its rows per second of work
    auto rate = [&](int i) { return share_[i] / std::max(seconds - waited[i], 0.05 * seconds); };
    double total = 0;
    for (int i = 0; i < nt; ++i) total += rate(i);
    // halfway to the balance point, within [0.5, 1.5] / nt (share i's new value needs only its
    // old one and the total)
    for (int i = 0; i < nt; ++i)
      share_[i] = 0.5 * share_[i] + 0.5 * std::clamp(rate(i) / total, 0.5 / nt, 1.5 / nt);
    double sum = 0;
    for (double s : share_) sum += s;
    for (double& s : share_) s /= sum;
  }

 private:
  std::vector<double> share_, cuts_, waits_;
};

// Whether a team shares a stage of few rows (the batch-1 decoder: 6 motors) or leaves it to
// thread 0. Shared, each thread runs products of 3 rows over every weight and the rows cross
// cores at each sync; alone, thread 0 runs 6 rows with nothing to exchange. Which is faster
// follows what the VM's vCPUs pay to share data, which changes by the minute: sharing wins when
// they sit on one core complex, thread 0 alone when they do not
// (bench/results/2026-12-18-batch1-team.md). So the team keeps timing both: the faster way on
// most passes, the other on kTrial passes in every kPeriod. The first pass after a change of way
// finds the other way's data in the caches and is not counted. Either way gives the same bits
// (our kernels; with Eigen's the stage stays with thread 0, models/anymorph.cpp).
class StageChoice {
 public:
  // This pass's way: shared (true) or thread 0 alone; at first each way for two passes.
  bool shared() const {
    if (!seen_[1]) return true;
    if (!seen_[0]) return false;
    const bool best = mean_[1] <= mean_[0];
    return pass_ % kPeriod >= kPeriod - kTrial ? !best : best;
  }
  // The stage took `seconds` the way shared() said; on to the next pass. A pass far slower than
  // its way's mean (the VM took the core away) counts as twice the mean.
  void update(double seconds) {
    if (!(seconds >= 0)) return;
    const int way = shared() ? 1 : 0;
    if (way == last_way_) {
      mean_[way] = seen_[way] ? kKeep * mean_[way] + (1 - kKeep) * std::min(seconds, 2 * mean_[way])
                              : seconds;
      seen_[way] = true;
    }
    last_way_ = way;
    ++pass_;
  }
  // The mean seconds of a way so far (0 before it is counted).
  double mean(bool shared_way) const { return mean_[shared_way ? 1 : 0]; }

  static constexpr long kPeriod = 64;  // passes per check of the other way
  static constexpr long kTrial = 4;    // passes of each check (the first not counted)

 private:
  static constexpr double kKeep = 0.9;  // weight of the old mean in each update (~10 passes)
  double mean_[2] = {0, 0};
  bool seen_[2] = {false, false};
  int last_way_ = -1;  // none yet
  long pass_ = 0;
};

// One pass shared by a team of `threads` OpenMP threads, a batch too small to slice:
// pass(team) on every thread, each with its Team. With `adapt` (only where a product's bits do
// not depend on its row count) the rows' cuts follow the threads' measured rates (split), and
// when `few_rows` (a decoder too small to cut well) whether the team shares that stage follows
// its timing (decoder); without, the team takes equal shares and leaves such a stage to thread 0.
// pass must stamp team.decoder_start on thread 0 as the stage of few rows begins.
template <bool adapt, class Pass>
void run_team(int threads, bool few_rows, TeamSplit& split, StageChoice& decoder, Pass&& pass) {
  SpinBarrier barrier;
  const double* cuts = nullptr;
  const bool share_decoder = !few_rows || (adapt && decoder.shared());
  std::chrono::steady_clock::time_point decoder_start{};
  const auto start = std::chrono::steady_clock::now();
#pragma omp parallel num_threads(threads)
  {
#pragma omp single
    if constexpr (adapt) {
      cuts = split.cuts(omp_get_num_threads());
      barrier.init(omp_get_num_threads(), split.waits());
    } else {
      barrier.init(omp_get_num_threads());
    }
    pass(Team{omp_get_thread_num(), omp_get_num_threads(), &barrier, cuts, share_decoder,
              few_rows ? &decoder_start : nullptr});
  }
  const auto end = std::chrono::steady_clock::now();
  // Rates from the shared part of the pass only: the team's last sync ends it (a stage of too
  // few rows may run on thread 0 alone after it).
  if constexpr (adapt) {
    const auto shared_end = std::max(barrier.released(), start);  // start: the team never synced
    split.update(split.waited(), std::chrono::duration<double>(shared_end - start).count());
    if (few_rows && decoder_start > start)
      decoder.update(std::chrono::duration<double>(end - decoder_start).count());
  }
}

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
