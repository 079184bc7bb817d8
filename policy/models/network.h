// The one interface the RL code trains, evaluates and saves: a policy network (actor or critic)
// of any of the three families of the paper's comparison. AnyMorph (policy/models/anymorph.h) needs
// only the tokens; the limb-based baselines (Amorpheus, policy/models/amorpheus.h; SMP,
// policy/models/smp.h) also need the body tree and one observation block and one action per limb:
// the limb view.
//
// Usage (as Model, through an opaque workspace so that each family keeps its own caches):
//   std::unique_ptr<Network<float>> net = make_network<float>(spec, Kind::Actor);  // families.h
//   auto ws = net->make_workspace();
//   net->forward(*ws, in, out);                       // out [B, N_A]
//   net->zero_grad();  net->backward(*ws, dout, {});  // grads() += d(sum(out * dout))/d theta
#pragma once
#include <algorithm>
#include <cstdint>
#include <map>
#include <memory>
#include <span>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "morphologies/tokens.h"
#include "policy/models/anymorph.h"
#include "policy/nn/params.h"

namespace anymorph::policy {

// The limb view of one morphology (morphologies/library.h limb_view builds it): bodies in
// observation order (pre-order), each owning 19 consecutive observation values.
struct LimbView {
  std::span<const int> parent;      // [N_B] parent body index, -1 for the root (parent < body)
  std::span<const int> motor_body;  // [N_A] the body each action value drives (distinct, > 0)
};

template <class T>
struct NetInputs {
  std::span<const int64_t> obs_ids;  // [N_S] observation tokens (AnyMorph)
  std::span<const int64_t> act_ids;  // [N_A] motor tokens (AnyMorph)
  LimbView limbs;                    // body tree (baselines); N_S = 19 N_B
  const T* state = nullptr;          // [B, N_S]
  const T* action = nullptr;         // [B, N_A], critic only
  int batch = 0;                     // B
};
// A baseline's inputs (N_S = 19 N_B) restricted to the n samples starting at b0.
template <class T>
NetInputs<T> slice_limb_inputs(NetInputs<T> in, int b0, int n) {
  const std::size_t Ns = morph::kObsPerBody * in.limbs.parent.size(),
                    Na = in.limbs.motor_body.size();
  in.state += b0 * Ns;
  if (in.action) in.action += b0 * Na;
  in.batch = n;
  return in;
}

// A baseline's forward over per-thread batch slices (policy/exec/slices.h): `pass(part, inputs,
// out)` runs the whole network on one slice into that slice's part of the workspace.
template <class T, class Workspace, class SlicePass>
void run_limb_slices(Workspace& ws, const NetInputs<T>& in, T* out, SlicePass pass) {
  const std::size_t Na = in.limbs.motor_body.size();
  ws.slices.plan(in.batch);
  ws.parts.resize(ws.slices.count());
  ws.slices.run([&](int c, int b0, int n) {
    pass(ws.parts[c], slice_limb_inputs(in, b0, n), out + static_cast<std::size_t>(b0) * Na);
  });
  ws.B = in.batch;
}

// Its backward: `pass(part, d_param or null, dout, request)` per slice, the slices' parameter
// gradients summed in slice order into grads (when the request asks for them).
template <class T, class Workspace, class SlicePass>
void run_limb_slices_backward(Workspace& ws, const std::string& family, Kind kind,
                              std::span<T> grads, const T* dout, const BackwardRequest<T>& req,
                              SlicePass pass) {
  if (ws.B == 0 || ws.parts.empty())
    throw std::logic_error(family + " backward: no forward pass on this workspace");
  if (req.d_action && kind != Kind::Critic)
    throw std::invalid_argument(family + " backward: only the critic has d_action");
  const std::size_t Ns = ws.parts[0].Ns, Na = ws.parts[0].Na;
  ws.slices.run_backward(req.param_grads ? grads.data() : nullptr, grads.size(),
                         [&](int c, int b0, T* dPc) {
                           pass(ws.parts[c], dPc, dout + static_cast<std::size_t>(b0) * Na,
                                slice_request(req, b0, Ns, Na));
                         });
}

// What a forward keeps for its backward; each family derives its own.
struct NetWorkspace {
  virtual ~NetWorkspace() = default;
};

template <class T>
class Network {
 public:
  virtual ~Network() = default;

  virtual const std::string& family() const = 0;  // "anymorph", "amorpheus" or "smp"
  virtual Kind kind() const = 0;
  virtual bool needs_limbs() const = 0;  // the baselines read NetInputs::limbs
  // Names (PyTorch state_dict names), shapes and offsets of params() / grads().
  virtual const TensorList& tensors() const = 0;
  // The sizes, as safetensors __metadata__ (with "model" = family() and "kind").
  virtual std::map<std::string, std::string> metadata() const = 0;

  virtual std::span<T> params() = 0;
  virtual std::span<const T> params() const = 0;
  virtual std::span<T> grads() = 0;
  virtual std::span<const T> grads() const = 0;
  virtual void zero_grad() = 0;
  virtual void init(uint64_t seed) = 0;
  // Same family, sizes and kind required (throws std::invalid_argument otherwise).
  virtual void copy_params_from(const Network& other) = 0;

  virtual std::unique_ptr<NetWorkspace> make_workspace() const = 0;
  // out [B, N_A]: tanh actions (actor) or per-motor Q values (critic).
  virtual void forward(NetWorkspace& ws, const NetInputs<T>& in, T* out) const = 0;
  // Backward of the latest forward on ws, dout = d(loss)/d(out) [B, N_A]; accumulates (+=).
  virtual void backward(NetWorkspace& ws, const T* dout, const BackwardRequest<T>& req) = 0;

  // AnyMorph's last decoder layer's cross-attention [B, N_A, N_S] of ws's forward; the baselines
  // have none (false).
  virtual bool has_cross_attention() const { return false; }
  virtual void cross_attention_last(const NetWorkspace&, T*) const {}

  // How float products round (gemm.h); `highest` unless set. Not saved with the weights.
  virtual MatmulPrecision matmul_precision() const = 0;
  virtual void set_matmul_precision(MatmulPrecision p) = 0;

  // The observation layout the network reads (sim::Observation's name, kObservationLayouts):
  // environments that feed it use this layout, and its file keeps it.
  const std::string& observation() const { return observation_; }
  void set_observation(const std::string& layout);

 private:
  std::string observation_ = "benchmark";
};

// The names of sim::Observation's layouts (policy does not depend on sim).
inline constexpr const char* kObservationLayouts[] = {"benchmark", "restricted"};

template <class T>
void Network<T>::set_observation(const std::string& layout) {
  for (const char* name : kObservationLayouts)
    if (layout == name) {
      observation_ = layout;
      return;
    }
  throw std::invalid_argument("unknown observation layout '" + layout +
                              "' (choose benchmark or restricted)");
}

// The plumbing the limb-based baselines share: a layout (config, kind, tensors) built from the
// config, and flat parameter and gradient buffers over its tensors. A family derives from it and
// adds family(), metadata(), init, forward and backward. `Layout` has members cfg, kind, tensors
// and a constructor Layout(cfg, kind).
template <class T, class Layout>
class LayoutNetwork : public Network<T> {
 public:
  using Config = decltype(Layout::cfg);
  LayoutNetwork(const Config& cfg, Kind kind)
      : layout_(cfg, kind), params_(layout_.tensors.total()), grads_(layout_.tensors.total()) {}

  const Config& config() const { return layout_.cfg; }
  const Layout& layout() const { return layout_; }

  Kind kind() const override { return layout_.kind; }
  bool needs_limbs() const override { return true; }
  const TensorList& tensors() const override { return layout_.tensors; }
  std::span<T> params() override { return params_; }
  std::span<const T> params() const override { return params_; }
  std::span<T> grads() override { return grads_; }
  std::span<const T> grads() const override { return grads_; }
  void zero_grad() override { std::fill(grads_.begin(), grads_.end(), T(0)); }
  void copy_params_from(const Network<T>& other) override {
    const auto* o = dynamic_cast<const LayoutNetwork*>(&other);
    if (!o || !(o->config() == config()) || o->kind() != kind())
      throw std::invalid_argument("copy_params_from: networks differ in family, sizes or kind");
    params_ = o->params_;
  }
  MatmulPrecision matmul_precision() const override { return matmul_; }
  void set_matmul_precision(MatmulPrecision p) override { matmul_ = p; }

 protected:
  Layout layout_;
  Buffer<T> params_, grads_;
  MatmulPrecision matmul_ = MatmulPrecision::highest;
};

// ws as the workspace type W of the family `who`; throws when it is another family's.
template <class W>
W& workspace_as(NetWorkspace& ws, const char* who) {
  auto* w = dynamic_cast<W*>(&ws);
  if (!w) throw std::invalid_argument(std::string(who) + ": workspace of another model");
  return *w;
}

// Checks a limb view against the sizes of a forward; throws std::invalid_argument naming the
// problem (`who` names the model in the message).
void check_limbs(const LimbView& limbs, int n_s, int n_a, const char* who);
// children[b] = number of children of body b, for a parent array.
std::vector<int> child_counts(std::span<const int> parent);

// An integer size from safetensors __metadata__; throws naming the file and the key.
int metadata_int(const std::map<std::string, std::string>& md, const std::string& key,
                 const std::string& path);
// A real number from __metadata__, or `fallback` where the key is absent (files written before
// the key existed); a present value that is not a finite number throws naming file and key.
double metadata_double(const std::map<std::string, std::string>& md, const std::string& key,
                       const std::string& path, double fallback);
// The shortest text that reads back as the same double.
std::string metadata_number(double v);

// A family's config in __metadata__: Cfg::fields(cfg, visit) calls visit(key, field) for every
// size, the one list that its files, checkpoint records and specs are written from and read from.
template <class Cfg>
void write_config_metadata(const Cfg& c, std::map<std::string, std::string>& md) {
  Cfg::fields(c, [&](const char* key, const auto& v) {
    if constexpr (std::is_floating_point_v<std::decay_t<decltype(v)>>)
      md[key] = metadata_number(v);
    else
      md[key] = std::to_string(v);
  });
}
// Reads every field over `c`: an absent real number keeps c's value (a key newer than the
// file); an absent integer is an error naming the file, unless `ints_required` is false (then it
// keeps c's value too, e.g. a size inferred from the tensors' shapes).
template <class Cfg>
Cfg read_config_metadata(const std::map<std::string, std::string>& md, const std::string& path,
                         Cfg c, bool ints_required = true) {
  Cfg::fields(c, [&](const char* key, auto& v) {
    if constexpr (std::is_floating_point_v<std::decay_t<decltype(v)>>)
      v = metadata_double(md, key, path, v);
    else if (ints_required || md.count(key))
      v = metadata_int(md, key, path);
  });
  return c;
}

}  // namespace anymorph::policy
