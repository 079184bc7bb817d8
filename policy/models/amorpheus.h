// Amorpheus (Kurin et al. 2021, "My Body is a Cage"), the paper's first baseline: one token per
// body, a Transformer encoder over the bodies, one output per body.
//
//   x_b    [in]   body b's 19 observation values (critic: [19 values ; the body's action])
//   e_b    [d]    = sqrt(d) * encoder(x_b)                     (no positional encoding)
//   h      [N_B, d] = transformer_encoder(e)                   (post-norm layers, final LayerNorm)
//   z_b          = decoder([h_b ; x_b])                        Linear(d + in -> 1)
//   actor: a_j = tanh(z_{motor_body[j]});  critic: Q_j = z_{motor_body[j]}
// Bodies without a motor (the torso) produce no output: their z is dropped, so the critic's
// per-body Q values are one per motor, on the same [B, N_A] grid as AnyMorph's token critic, and
// TD3 (rl/td3.cpp) treats both alike. The torso's action input is 0.
//
// The encoder layers are policy/nn/transformer.h's, the code AnyMorph's encoder runs on. The whole
// network (outputs, every parameter gradient, d state, d action) agrees with the same module
// written with torch.nn.TransformerEncoder to 1e-9 in double (tests/policy/
// test_amorpheus_parity.cpp, fixture from tests/data/make_amorpheus_fixture.py, PyTorch 1.13),
// and its backward with finite differences (tests/policy/test_baselines.cpp).
// Parameter names are those of the authors' TransformerModel: encoder.*, transformer_encoder.*,
// decoder.*.
#pragma once
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "morphologies/tokens.h"
#include "policy/models/network.h"
#include "policy/nn/transformer.h"

namespace anymorph::policy {

struct AmorpheusConfig {
  int in = morph::kObsPerBody;  // observation values per body (docs/benchmark.md, Observations)
  int d_model = 128;            // token width
  int heads = 2;                // attention heads (divide d_model)
  int ff = 256;                 // feed-forward width
  int layers = 3;               // encoder layers

  template <class Self, class Visit>
  static void fields(Self& c, Visit&& v) {
    v("in", c.in), v("d", c.d_model), v("heads", c.heads), v("ff", c.ff), v("layers", c.layers);
  }

  // The sizes of Amorpheus's released configuration, as the AnyMorph paper ran it.
  static AmorpheusConfig paper() { return {}; }
  // CPU-scale runs: the same shape as ModelConfig::small (d 32, 2 heads, ff 64, 1 layer).
  static AmorpheusConfig small() { return {morph::kObsPerBody, 32, 2, 64, 1}; }
  // The same shape as ModelConfig::medium (d 64, 2 heads, ff 128, 2 layers).
  static AmorpheusConfig medium() { return {morph::kObsPerBody, 64, 2, 128, 2}; }
  void validate() const;  // throws std::invalid_argument naming the bad field
  bool operator==(const AmorpheusConfig&) const = default;
};

struct AmorpheusLayout {
  AmorpheusLayout(const AmorpheusConfig& cfg, Kind kind);
  AmorpheusConfig cfg;
  Kind kind;
  int in = 0;  // per-body input width: cfg.in (+1 for the critic's action)
  TensorList tensors;
  LinearLayout encoder;  // in -> d
  std::vector<EncoderLayerLayout> layers;
  LayerNormLayout norm;  // the stack's final LayerNorm
  LinearLayout decoder;  // d + in -> 1
};

template <class T>
class Amorpheus final : public LayoutNetwork<T, AmorpheusLayout> {
 public:
  Amorpheus(const AmorpheusConfig& cfg, Kind kind) : LayoutNetwork<T, AmorpheusLayout>(cfg, kind) {}

  const std::string& family() const override;
  std::map<std::string, std::string> metadata() const override;
  // Amorpheus's init_weights: encoder and decoder weights U(-0.1, 0.1), decoder bias 0; the
  // encoder layers keep PyTorch's TransformerEncoderLayer defaults (xavier in-projection, zero
  // attention biases, Linear defaults elsewhere, LayerNorm 1/0).
  void init(uint64_t seed) override;

  std::unique_ptr<NetWorkspace> make_workspace() const override;
  void forward(NetWorkspace& ws, const NetInputs<T>& in, T* out) const override;
  void backward(NetWorkspace& ws, const T* dout, const BackwardRequest<T>& req) override;

  static AmorpheusConfig config_from_metadata(const std::map<std::string, std::string>& md,
                                              const std::string& path);

 private:
  using LayoutNetwork<T, AmorpheusLayout>::layout_;
  using LayoutNetwork<T, AmorpheusLayout>::params_;
  using LayoutNetwork<T, AmorpheusLayout>::grads_;
};

extern template class Amorpheus<float>;
extern template class Amorpheus<double>;

}  // namespace anymorph::policy
