#include "policy/nn/params.h"

#include <stdexcept>

namespace anymorph::policy {

std::size_t TensorList::add(std::string name, std::vector<int64_t> shape) {
  if (find(name)) throw std::logic_error("tensor list: duplicate name " + name);
  std::size_t n = 1;
  for (int64_t s : shape) {
    if (s <= 0) throw std::logic_error("tensor list: non-positive dimension in " + name);
    n *= static_cast<std::size_t>(s);
  }
  specs_.push_back({std::move(name), std::move(shape), total_, n});
  total_ += n;
  return specs_.back().offset;
}

const TensorSpec* TensorList::find(std::string_view name) const {
  for (const auto& s : specs_)
    if (s.name == name) return &s;
  return nullptr;
}

std::string shape_string(const std::vector<int64_t>& shape) {
  std::string s = "[";
  for (std::size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + "]";
}

LinearLayout add_linear(TensorList& t, const std::string& prefix, int in, int out) {
  LinearLayout l;
  l.in = in;
  l.out = out;
  l.w = t.add(prefix + ".weight", {out, in});
  l.b = t.add(prefix + ".bias", {out});
  return l;
}

EmbeddingLayout add_embedding(TensorList& t, const std::string& prefix, int vocab, int dim) {
  return {t.add(prefix + ".weight", {vocab, dim}), vocab, dim};
}

LayerNormLayout add_layernorm(TensorList& t, const std::string& prefix, int dim) {
  LayerNormLayout l;
  l.dim = dim;
  l.g = t.add(prefix + ".weight", {dim});
  l.b = t.add(prefix + ".bias", {dim});
  return l;
}

AttentionLayout add_attention(TensorList& t, const std::string& prefix, int d, int heads) {
  AttentionLayout a;
  a.d = d;
  a.heads = heads;
  // Order as in MultiheadAttention's state_dict.
  a.in_w = t.add(prefix + ".in_proj_weight", {3 * d, d});
  a.in_b = t.add(prefix + ".in_proj_bias", {3 * d});
  a.out_w = t.add(prefix + ".out_proj.weight", {d, d});
  a.out_b = t.add(prefix + ".out_proj.bias", {d});
  return a;
}

EncoderLayerLayout add_encoder_layer(TensorList& t, const std::string& prefix, int d, int heads,
                                     int ff) {
  EncoderLayerLayout l;
  l.self_attn = add_attention(t, prefix + ".self_attn", d, heads);
  l.linear1 = add_linear(t, prefix + ".linear1", d, ff);
  l.linear2 = add_linear(t, prefix + ".linear2", ff, d);
  l.norm1 = add_layernorm(t, prefix + ".norm1", d);
  l.norm2 = add_layernorm(t, prefix + ".norm2", d);
  return l;
}

DecoderLayerLayout add_decoder_layer(TensorList& t, const std::string& prefix, int d, int heads,
                                     int ff) {
  DecoderLayerLayout l;
  l.self_attn = add_attention(t, prefix + ".self_attn", d, heads);
  l.cross_attn = add_attention(t, prefix + ".multihead_attn", d, heads);
  l.linear1 = add_linear(t, prefix + ".linear1", d, ff);
  l.linear2 = add_linear(t, prefix + ".linear2", ff, d);
  l.norm1 = add_layernorm(t, prefix + ".norm1", d);
  l.norm2 = add_layernorm(t, prefix + ".norm2", d);
  l.norm3 = add_layernorm(t, prefix + ".norm3", d);
  return l;
}

void require_field(bool ok, const char* config, const char* field, int value, const char* what) {
  if (!ok)
    throw std::invalid_argument(std::string(config) + " config: " + field + " = " +
                                std::to_string(value) + " " + what);
}

}  // namespace anymorph::policy
