// What a batch-1 team of two threads pays to share data on this machine: the forward at batch 1
// splits every layer's rows between the threads, and each reads the keys and values the other
// wrote (68 KB an encoder layer at the paper's size), then writes its own again in the next pass
// while the other core still holds them. Three measurements between two pinned threads:
//   round trip:   one cache line handed back and forth (a sync costs at least one);
//   remote read:  68 KB the other core has just written, then the same again, now local;
//   shared write: 103 KB (a thread's q|k|v rows) rewritten after the other core read them,
//                 against 103 KB no other core has touched.
// On the 2-vCPU VMs we measure on, the round trip is several times shorter when both vCPUs sit on
// one core complex than when they do not (figures: bench/results/2026-12-16-cores-probe.md).
// Not part of the build: g++ -O2 -march=native -std=c++20 -pthread -o /tmp/cores_probe
//   bench/cores_probe.cpp && /tmp/cores_probe [CPU_A CPU_B]   (default cpus 0 and 1)
#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <thread>
#include <vector>

namespace {

using Clock = std::chrono::steady_clock;

bool pin(int cpu) {
  cpu_set_t s;
  CPU_ZERO(&s);
  CPU_SET(cpu, &s);
  return pthread_setaffinity_np(pthread_self(), sizeof s, &s) == 0;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

double us_since(Clock::time_point t) {
  return std::chrono::duration<double, std::micro>(Clock::now() - t).count();
}

// A read and a write of n floats (n a multiple of 16) that the compiler keeps and vectorises:
// 16 independent sums, so that no chain of dependent additions hides the memory.
float sum(const float* p, int n) {
  float acc[16] = {};
  for (int i = 0; i < n; i += 16)
    for (int j = 0; j < 16; ++j) acc[j] += p[i + j];
  float s = 0;
  for (float x : acc) s += x;
  return s;
}

void fill(float* p, int n, float x) {
  for (int i = 0; i < n; ++i) p[i] = x + static_cast<float>(i);
}

void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#endif
}

// Each step of the handshake waits for the other thread's turn.
void wait_for(const std::atomic<int>& turn, int value) {
  while (turn.load(std::memory_order_acquire) != value) cpu_relax();
}

}  // namespace

int main(int argc, char** argv) {
  const int cpu_a = argc > 2 ? std::atoi(argv[1]) : 0, cpu_b = argc > 2 ? std::atoi(argv[2]) : 1;
  if (argc != 1 && argc != 3) {
    std::fprintf(stderr, "usage: %s [CPU_A CPU_B]\n", argv[0]);
    return 2;
  }
  if (!pin(cpu_a)) {
    std::fprintf(stderr, "cores_probe: cannot run on cpu %d\n", cpu_a);
    return 1;
  }
  // B pins itself first and says whether it could (-1: no, 1: yes); unpinned, it could share A's
  // cpu, and every handoff would wait for a scheduler tick.
  alignas(64) static std::atomic<int> line{0};
  const int trips = 200000;
  std::thread echo([&] {
    if (!pin(cpu_b)) {
      line.store(-1, std::memory_order_release);
      return;
    }
    line.store(1, std::memory_order_release);
    for (int i = 0; i < trips; ++i) {
      wait_for(line, 2 * i + 2);
      line.store(2 * i + 3, std::memory_order_release);
    }
  });
  while (line.load(std::memory_order_acquire) == 0) cpu_relax();
  if (line.load(std::memory_order_acquire) < 0) {
    echo.join();
    std::fprintf(stderr, "cores_probe: cannot run on cpu %d\n", cpu_b);
    return 1;
  }
  // Round trip: the counter bumped by each side in turn.
  const auto t0 = Clock::now();
  for (int i = 0; i < trips; ++i) {
    line.store(2 * i + 2, std::memory_order_release);
    wait_for(line, 2 * i + 3);
  }
  const double round_trip_ns = us_since(t0) * 1e3 / trips;
  echo.join();

  // Remote read and shared write, in turns: B writes `remote`; A reads it twice, then writes
  // `shared` (which B read in the round before) and `priv`; B reads `shared`.
  constexpr int kRemote = 68 * 1024 / 4, kShared = 103 * 1024 / 4, reps = 2000;
  std::vector<float> storage(kRemote + 2 * kShared + 16);
  float* base = storage.data();  // from the next 64-byte line on
  while (reinterpret_cast<std::uintptr_t>(base) % 64) ++base;
  float* remote = base;              // written by B, read by A
  float* shared = remote + kRemote;  // written by A, read by B
  float* priv = shared + kShared;    // A's alone
  static std::atomic<int> turn{0};
  std::vector<double> t_remote, t_local, t_shared, t_private;
  volatile float sink = 0;
  std::thread other([&] {
    pin(cpu_b);
    for (int r = 0; r < reps; ++r) {
      wait_for(turn, 4 * r + 1);
      fill(remote, kRemote, static_cast<float>(r));
      turn.store(4 * r + 2, std::memory_order_release);
      wait_for(turn, 4 * r + 3);
      sink = sink + sum(shared, kShared);
      turn.store(4 * r + 4, std::memory_order_release);
    }
  });
  for (int r = 0; r < reps; ++r) {
    turn.store(4 * r + 1, std::memory_order_release);
    wait_for(turn, 4 * r + 2);
    auto t = Clock::now();
    sink = sink + sum(remote, kRemote);
    t_remote.push_back(us_since(t));
    t = Clock::now();
    sink = sink + sum(remote, kRemote);
    t_local.push_back(us_since(t));
    t = Clock::now();
    fill(shared, kShared, static_cast<float>(r));
    t_shared.push_back(us_since(t));
    t = Clock::now();
    fill(priv, kShared, static_cast<float>(r));
    t_private.push_back(us_since(t));
    turn.store(4 * r + 3, std::memory_order_release);
    wait_for(turn, 4 * r + 4);
  }
  other.join();
  std::printf(
      "cpus %d and %d: round trip %.0f ns; read 68 KB the other wrote %.2f us (again, local: "
      "%.2f us); write 103 KB the other read %.2f us (private: %.2f us)\n",
      cpu_a, cpu_b, round_trip_ns, median(t_remote), median(t_local), median(t_shared),
      median(t_private));
  return 0;
}
