// The three policy families of the paper's comparison behind policy/models/network.h's interface:
// their sizes in one spec, a factory, and safetensors files for any of them.
//   anymorph   policy/models/anymorph.h   tokens only (Trabucco et al. 2022)
//   amorpheus  policy/models/amorpheus.h  Transformer over bodies (Kurin et al. 2021)
//   smp        policy/models/smp.h        both-way message passing over the body tree (Huang et al.
//   2020)
#pragma once
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "policy/models/amorpheus.h"
#include "policy/models/anymorph.h"
#include "policy/models/network.h"
#include "policy/models/smp.h"

namespace anymorph::policy {

// "anymorph", "amorpheus", "smp".
const std::vector<std::string>& network_families();
// Throws std::invalid_argument listing the valid names when `family` is not one of them.
void check_family(const std::string& family, const std::string& what = "model");

// Which family and its sizes; only the named family's config is used.
struct NetworkSpec {
  std::string family = "anymorph";
  ModelConfig anymorph = ModelConfig::small();
  AmorpheusConfig amorpheus = AmorpheusConfig::small();
  SmpConfig smp = SmpConfig::small();
};

// AnyMorph's Model behind the Network interface (anymorph.h unchanged: the adapter forwards).
template <class T>
class AnyMorphNetwork final : public Network<T> {
 public:
  AnyMorphNetwork(const ModelConfig& cfg, Kind kind) : m_(cfg, kind) {}
  explicit AnyMorphNetwork(Model<T> m) : m_(std::move(m)) {}

  Model<T>& model() { return m_; }
  const Model<T>& model() const { return m_; }

  const std::string& family() const override;
  Kind kind() const override { return m_.kind(); }
  bool needs_limbs() const override { return false; }
  const TensorList& tensors() const override { return m_.tensors(); }
  std::map<std::string, std::string> metadata() const override;
  std::span<T> params() override { return m_.params(); }
  std::span<const T> params() const override { return m_.params(); }
  std::span<T> grads() override { return m_.grads(); }
  std::span<const T> grads() const override { return m_.grads(); }
  void zero_grad() override { m_.zero_grad(); }
  void init(uint64_t seed) override { m_.init(seed); }
  void copy_params_from(const Network<T>& other) override;
  std::unique_ptr<NetWorkspace> make_workspace() const override;
  void forward(NetWorkspace& ws, const NetInputs<T>& in, T* out) const override;
  void backward(NetWorkspace& ws, const T* dout, const BackwardRequest<T>& req) override;
  bool has_cross_attention() const override { return true; }
  void cross_attention_last(const NetWorkspace& ws, T* out) const override;
  MatmulPrecision matmul_precision() const override { return m_.matmul_precision(); }
  void set_matmul_precision(MatmulPrecision p) override { m_.set_matmul_precision(p); }

 private:
  Model<T> m_;
};

template <class T>
std::unique_ptr<Network<T>> make_network(const NetworkSpec& spec, Kind kind);

// The spec (family and sizes) of a network, e.g. to rebuild it.
template <class T>
NetworkSpec spec_of_network(const Network<T>& net);

// safetensors with PyTorch names and the network's metadata (AnyMorph: exactly save_model's file).
void save_network(const std::string& path, const Network<float>& net);
// Reads any family's file (no "model" key: AnyMorph); `expect` (if not null) is the kind the
// caller needs, and a file of the other kind is an error naming both.
std::unique_ptr<Network<float>> load_network(const std::string& path, const Kind* expect = nullptr);

// Amorpheus and SMP's metadata keys, for the checkpoint's record of the network.
std::string spec_to_string(const NetworkSpec& spec);
NetworkSpec spec_from_string(const std::string& text, const std::string& source);

extern template class AnyMorphNetwork<float>;
extern template class AnyMorphNetwork<double>;

}  // namespace anymorph::policy
