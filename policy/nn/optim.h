// Optimisation steps with PyTorch 1.13's exact semantics: torch.optim.Adam (single-tensor path),
// torch.nn.utils.clip_grad_norm_, and the Polyak averaging of TD3's target networks.
#pragma once
#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <span>
#include <vector>

namespace anymorph::policy {

// One parameter buffer and its gradient (e.g. Model::params(), Model::grads()).
template <class T>
struct ParamRef {
  std::span<T> params;
  std::span<const T> grads;
};

struct AdamConfig {
  double lr = 1e-3;  // torch.optim.Adam defaults
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-8;
  double weight_decay = 0.0;  // L2 added to the gradient, as Adam (not AdamW)
};

// Adam over a fixed group of buffers (their total size is fixed at construction):
//   g += wd * p;  m = b1 m + (1-b1) g;  v = b2 v + (1-b2) g^2;
//   p -= lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps)
template <class T>
class Adam {
 public:
  Adam(std::size_t size, const AdamConfig& cfg) : cfg_(cfg), m_(size), v_(size) {}
  // One step over the buffers, in the same order and sizes every call.
  void step(std::span<const ParamRef<T>> group);
  void step(std::initializer_list<ParamRef<T>> group) {
    step(std::span<const ParamRef<T>>(group.begin(), group.size()));
  }
  int64_t steps() const { return t_; }
  const AdamConfig& config() const { return cfg_; }
  void set_lr(double lr) { cfg_.lr = lr; }
  std::span<const T> exp_avg() const { return m_; }
  std::span<const T> exp_avg_sq() const { return v_; }
  // Checkpoint restore: the moments and the step count.
  std::span<T> exp_avg_mut() { return m_; }
  std::span<T> exp_avg_sq_mut() { return v_; }
  void set_steps(int64_t t) { t_ = t; }

 private:
  AdamConfig cfg_;
  std::vector<T> m_, v_;
  int64_t t_ = 0;
};

// clip_grad_norm_: total = ||all gradients||_2 (accumulated in double); when
// coef = max_norm / (total + 1e-6) < 1 every gradient is multiplied by coef. Returns total.
template <class T>
double clip_grad_norm(std::initializer_list<std::span<T>> grads, double max_norm);
template <class T>
double clip_grad_norm(std::span<const std::span<T>> grads, double max_norm);

// target = (1 - tau) * target + tau * source, as `pt.mul_(1 - tau).add_(tau * p)`.
template <class T>
void polyak_update(std::span<T> target, std::span<const T> source, double tau);

}  // namespace anymorph::policy
