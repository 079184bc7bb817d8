// The project's one random-number generator and its seed streams. Every stream is
// std::mt19937_64 with our own transforms of its bits, so a seed gives the same numbers with
// every standard library; the seed of each stream is derived from the run's seed here, by
// SplitMix64 mixing (Steele et al. 2014), so that streams for different purposes are
// independent.
#pragma once
#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>

namespace anymorph::core {

// --- seed streams -------------------------------------------------------------------------------

// 2^64 / phi, the golden-ratio increment of SplitMix64 and of our seed derivations.
inline constexpr uint64_t kGoldenGamma = 0x9E3779B97F4A7C15ull;

// SplitMix64's finaliser: a bijective mix of the bits of z.
constexpr uint64_t mix64(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// One step of SplitMix64 from state x: the generator's output for x.
constexpr uint64_t splitmix64(uint64_t x) {
  return mix64(x + kGoldenGamma);
}

// A seed for (run seed, stream, a, b): independent streams per purpose (training's episode
// resets and exploration noise, rl/trainer.cpp). a < 2^24 and b < 2^24 keep the fields apart.
constexpr uint64_t mix_seed(uint64_t seed, uint64_t stream, uint64_t a, uint64_t b = 0) {
  return mix64(seed * kGoldenGamma ^ (stream << 48) ^ (a << 24) ^ b);
}

// The k-th seed of a run's small set of learner streams (TD3's minibatch indices, its target
// noise): seed * kGoldenGamma + k.
constexpr uint64_t stream_seed(uint64_t seed, uint64_t k) {
  return seed * kGoldenGamma + k;
}

// --- draws --------------------------------------------------------------------------------------

// Uniform in [0, 1) from the top 53 bits of one draw.
inline double uniform01(std::mt19937_64& g) {
  return static_cast<double>(g() >> 11) * 0x1.0p-53;
}

// Standard normal by Box-Muller from two uniform draws (the second value is dropped).
inline double normal(std::mt19937_64& g) {
  const double u1 = 1.0 - uniform01(g);  // (0, 1]: log is finite
  const double u2 = uniform01(g);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

class Rng {
 public:
  explicit Rng(uint64_t seed) : gen_(seed) {}
  // Uniform in [0, 1) with 53 random bits.
  double uniform() { return uniform01(gen_); }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  // Uniform in [-a, a), as a * (2u - 1).
  double symmetric(double a) { return a * (2 * uniform() - 1); }
  double normal() { return core::normal(gen_); }

  // The engine itself, for checkpoints (its state streams with << and >>).
  std::mt19937_64& engine() { return gen_; }
  const std::mt19937_64& engine() const { return gen_; }

 private:
  std::mt19937_64 gen_;
};

}  // namespace anymorph::core
