// Replay buffer for one morphology: preallocated float32 ring of transitions.
// One buffer per training morphology, because observation and action sizes differ between bodies.
#pragma once

#include <cstddef>
#include <cstdint>
#include <iosfwd>
#include <random>
#include <span>
#include <vector>

namespace anymorph::rl {

// A sampled minibatch, row-major: obs [B, obs_dim], act [B, act_dim], reward [B], next_obs
// [B, obs_dim], not_done [B] (0 where the transition ended in a true terminal state; 1 for
// time-outs, which are not terminal for TD3).
struct Batch {
  int size = 0;
  std::vector<float> obs, act, reward, next_obs, not_done;
};

class ReplayBuffer {
 public:
  ReplayBuffer(std::size_t capacity, int obs_dim, int act_dim);

  // Appends one transition, overwriting the oldest once full. Throws on size mismatch or a
  // non-finite value, so a NaN never enters the buffer.
  void add(std::span<const double> obs, std::span<const double> act, double reward,
           std::span<const double> next_obs, bool terminal);

  // Fills `out` with `batch` transitions drawn uniformly with replacement.
  void sample(int batch, std::mt19937_64& rng, Batch& out) const;

  std::size_t size() const { return size_; }
  std::size_t capacity() const { return capacity_; }
  int obs_dim() const { return obs_dim_; }
  int act_dim() const { return act_dim_; }

  // Binary (de)serialisation for checkpoints; `read` checks the dimensions.
  void write(std::ostream& os) const;
  void read(std::istream& is);

 private:
  std::size_t capacity_;
  int obs_dim_, act_dim_;
  std::size_t size_ = 0, next_ = 0;
  std::vector<float> obs_, act_, reward_, next_obs_, not_done_;
};

}  // namespace anymorph::rl
