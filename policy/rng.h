// Seeded random numbers with our own transforms of std::mt19937_64, so that a seed gives the
// same initialisation with every standard library.
#pragma once
#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>

namespace anymorph::policy {

class Rng {
 public:
  explicit Rng(uint64_t seed) : gen_(seed) {}
  // Uniform in [0, 1) with 53 random bits.
  double uniform() { return static_cast<double>(gen_() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  // Standard normal by Box-Muller (one value per call; the second is dropped for simplicity).
  double normal() {
    const double u1 = 1.0 - uniform();  // (0, 1]: log is finite
    const double u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
  }

  // The engine itself, for checkpoints (its state streams with << and >>).
  std::mt19937_64& engine() { return gen_; }
  const std::mt19937_64& engine() const { return gen_; }

 private:
  std::mt19937_64 gen_;
};

}  // namespace anymorph::policy
