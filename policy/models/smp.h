// SMP, Shared Modular Policies with both-way message passing (Huang et al. 2020), the paper's
// second baseline. One module shared by every body sends messages up the tree, a second one sends
// them down and outputs each body's action.
//
//   bottom-up, leaves to root (reverse pre-order), per body b with input x_b [in]:
//     n1   = normalize(fc1(x_b))                                   [up]
//     c    = tanh([n1 ; up_{child 0} ; ... ; up_{child C-1}])     [up + msg C], zeros if absent
//     up_b = normalize(fc3(tanh(fc2(c))))                          [msg]
//   top-down, root to leaves (pre-order):
//     t_b    = tanh([up_b ; slot k of down_{parent}])              [2 msg], zeros at the root
//     z_b    = action_base(t_b)   MLP(h1, h2) -> 1;  actor: a = tanh(z), critic: Q = z
//     down_b = normalize(msg_base(t_b))  MLP(h1, h2) -> msg C      (bodies with children only)
//   child k of a parent (children in pre-order) reads slot k; C = max_children.
// x_b is the body's 19 observation values (critic: and its action, 0 for the torso). As in
// Amorpheus (policy/models/amorpheus.h), the torso's output is dropped: out is [B, N_A].
// normalize(v) = v / max(||v||_2, 1e-12), as F.normalize. Linear layers keep nn.Linear's default
// initialisation (the authors' code does not re-initialise). Names follow the authors' modules:
// up.fc{1,2,3}, down.action_base.l{1,2,3}, down.msg_base.l{1,2,3}. Backward checked by finite
// differences (tests/policy/test_baselines.cpp).
#pragma once
#include <cstdint>
#include <map>
#include <memory>
#include <string>

#include "morphologies/tokens.h"
#include "policy/models/network.h"

namespace anymorph::policy {

struct SmpConfig {
  int in = morph::kObsPerBody;  // observation values per body
  int msg = 32;                 // message size
  int up_hidden = 64;           // width of fc1 and fc2 of the bottom-up module
  int hidden1 = 400;            // top-down MLPs' first hidden layer
  int hidden2 = 300;            // ... and second
  int max_children = 2;  // down-message slots: the most children of a body in the training set

  template <class Self, class Visit>
  static void fields(Self& c, Visit&& v) {
    v("in", c.in), v("msg", c.msg), v("up_hidden", c.up_hidden), v("hidden1", c.hidden1);
    v("hidden2", c.hidden2), v("max_children", c.max_children);
  }

  // SMP's released sizes, as the AnyMorph paper ran it.
  static SmpConfig paper() { return {}; }
  // CPU-scale runs: the (400, 300) MLPs, which are ~95% of SMP's arithmetic, become (64, 64).
  static SmpConfig small() { return {morph::kObsPerBody, 32, 64, 64, 64, 2}; }
  // Between the two: (128, 128) top-down MLPs.
  static SmpConfig medium() { return {morph::kObsPerBody, 32, 64, 128, 128, 2}; }
  void validate() const;  // throws std::invalid_argument naming the bad field
  bool operator==(const SmpConfig&) const = default;
};

struct SmpLayout {
  SmpLayout(const SmpConfig& cfg, Kind kind);
  SmpConfig cfg;
  Kind kind;
  int in = 0;  // per-body input width: cfg.in (+1 for the critic's action)
  TensorList tensors;
  LinearLayout fc1, fc2, fc3;  // in -> up; up + msg C -> up; up -> msg
  LinearLayout a1, a2, a3;     // 2 msg -> h1 -> h2 -> 1
  LinearLayout m1, m2, m3;     // 2 msg -> h1 -> h2 -> msg C
};

template <class T>
class Smp final : public LayoutNetwork<T, SmpLayout> {
 public:
  Smp(const SmpConfig& cfg, Kind kind) : LayoutNetwork<T, SmpLayout>(cfg, kind) {}

  const std::string& family() const override;
  std::map<std::string, std::string> metadata() const override;
  void init(uint64_t seed) override;  // nn.Linear defaults: U(+-1/sqrt(in)) for weight and bias

  std::unique_ptr<NetWorkspace> make_workspace() const override;
  // Throws when a body has more children than max_children (a held-out body the model has no
  // message slots for).
  void forward(NetWorkspace& ws, const NetInputs<T>& in, T* out) const override;
  void backward(NetWorkspace& ws, const T* dout, const BackwardRequest<T>& req) override;

  static SmpConfig config_from_metadata(const std::map<std::string, std::string>& md,
                                        const std::string& path);

 private:
  using LayoutNetwork<T, SmpLayout>::layout_;
  using LayoutNetwork<T, SmpLayout>::params_;
  using LayoutNetwork<T, SmpLayout>::grads_;
};

extern template class Smp<float>;
extern template class Smp<double>;

}  // namespace anymorph::policy
