#include "rl/replay.h"

#include <algorithm>
#include <cmath>
#include <istream>
#include <ostream>
#include <stdexcept>
#include <string>

namespace anymorph::rl {

ReplayBuffer::ReplayBuffer(std::size_t capacity, int obs_dim, int act_dim)
    : capacity_(capacity), obs_dim_(obs_dim), act_dim_(act_dim) {
  if (capacity == 0 || obs_dim <= 0 || act_dim <= 0)
    throw std::invalid_argument("ReplayBuffer: capacity, obs_dim and act_dim must be positive");
  obs_.resize(capacity * obs_dim);
  next_obs_.resize(capacity * obs_dim);
  act_.resize(capacity * act_dim);
  reward_.resize(capacity);
  not_done_.resize(capacity);
}

static void copy_checked(float* dst, std::span<const double> src, std::size_t want,
                         const char* field) {
  if (src.size() != want)
    throw std::invalid_argument(std::string("ReplayBuffer::add: ") + field + " has " +
                                std::to_string(src.size()) + " values, expected " +
                                std::to_string(want));
  for (std::size_t i = 0; i < want; ++i) {
    if (!std::isfinite(src[i]))
      throw std::invalid_argument(std::string("ReplayBuffer::add: non-finite ") + field + "[" +
                                  std::to_string(i) + "]");
    dst[i] = static_cast<float>(src[i]);
  }
}

void ReplayBuffer::add(std::span<const double> obs, std::span<const double> act, double reward,
                       std::span<const double> next_obs, bool terminal) {
  if (!std::isfinite(reward)) throw std::invalid_argument("ReplayBuffer::add: non-finite reward");
  const std::size_t i = next_;
  copy_checked(&obs_[i * obs_dim_], obs, obs_dim_, "obs");
  copy_checked(&act_[i * act_dim_], act, act_dim_, "action");
  copy_checked(&next_obs_[i * obs_dim_], next_obs, obs_dim_, "next_obs");
  reward_[i] = static_cast<float>(reward);
  not_done_[i] = terminal ? 0.f : 1.f;
  next_ = (next_ + 1) % capacity_;
  if (size_ < capacity_) ++size_;
}

void ReplayBuffer::sample(int batch, std::mt19937_64& rng, Batch& out) const {
  if (size_ == 0) throw std::logic_error("ReplayBuffer::sample on an empty buffer");
  out.size = batch;
  out.obs.resize(std::size_t(batch) * obs_dim_);
  out.next_obs.resize(std::size_t(batch) * obs_dim_);
  out.act.resize(std::size_t(batch) * act_dim_);
  out.reward.resize(batch);
  out.not_done.resize(batch);
  for (int b = 0; b < batch; ++b) {
    // Modulo bias is below 1e-12 for any realistic buffer size against a 64-bit draw.
    const std::size_t i = rng() % size_;
    std::copy_n(&obs_[i * obs_dim_], obs_dim_, &out.obs[std::size_t(b) * obs_dim_]);
    std::copy_n(&next_obs_[i * obs_dim_], obs_dim_, &out.next_obs[std::size_t(b) * obs_dim_]);
    std::copy_n(&act_[i * act_dim_], act_dim_, &out.act[std::size_t(b) * act_dim_]);
    out.reward[b] = reward_[i];
    out.not_done[b] = not_done_[i];
  }
}

template <class T>
static void put(std::ostream& os, const T& v) {
  os.write(reinterpret_cast<const char*>(&v), sizeof(T));
}
template <class T>
static T get(std::istream& is) {
  T v{};
  if (!is.read(reinterpret_cast<char*>(&v), sizeof(T)))
    throw std::runtime_error("replay buffer data is truncated");
  return v;
}
static void put_floats(std::ostream& os, const std::vector<float>& v, std::size_t n) {
  os.write(reinterpret_cast<const char*>(v.data()), std::streamsize(n * sizeof(float)));
}
static void get_floats(std::istream& is, std::vector<float>& v, std::size_t n) {
  if (!is.read(reinterpret_cast<char*>(v.data()), std::streamsize(n * sizeof(float))))
    throw std::runtime_error("replay buffer data is truncated");
}

void ReplayBuffer::write(std::ostream& os) const {
  put<uint64_t>(os, capacity_);
  put<int32_t>(os, obs_dim_);
  put<int32_t>(os, act_dim_);
  put<uint64_t>(os, size_);
  put<uint64_t>(os, next_);
  // Only the filled prefix is meaningful: before wrapping, that is rows [0, size).
  put_floats(os, obs_, size_ * obs_dim_);
  put_floats(os, next_obs_, size_ * obs_dim_);
  put_floats(os, act_, size_ * act_dim_);
  put_floats(os, reward_, size_);
  put_floats(os, not_done_, size_);
}

void ReplayBuffer::read(std::istream& is) {
  const auto cap = get<uint64_t>(is);
  const auto od = get<int32_t>(is);
  const auto ad = get<int32_t>(is);
  if (cap != capacity_ || od != obs_dim_ || ad != act_dim_)
    throw std::runtime_error("replay buffer in checkpoint has capacity " + std::to_string(cap) +
                             ", obs " + std::to_string(od) + ", act " + std::to_string(ad) +
                             "; this run expects " + std::to_string(capacity_) + ", " +
                             std::to_string(obs_dim_) + ", " + std::to_string(act_dim_));
  const auto sz = get<uint64_t>(is);
  const auto nx = get<uint64_t>(is);
  if (sz > capacity_ || nx >= capacity_ || (sz < capacity_ && nx != sz))
    throw std::runtime_error("replay buffer in checkpoint has inconsistent counters");
  size_ = sz;
  next_ = nx;
  get_floats(is, obs_, size_ * obs_dim_);
  get_floats(is, next_obs_, size_ * obs_dim_);
  get_floats(is, act_, size_ * act_dim_);
  get_floats(is, reward_, size_);
  get_floats(is, not_done_, size_);
}

}  // namespace anymorph::rl
