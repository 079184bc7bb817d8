// The parameter list of a model, defined once: names (PyTorch's), shapes and offsets into one
// contiguous buffer. Values, gradients, Adam moments and checkpoints all share this layout, so
// each of them is a single loop over the buffer or over the list.
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace anymorph::policy {

struct TensorSpec {
  std::string name;            // e.g. "transformer.encoder.layers.0.self_attn.in_proj_weight"
  std::vector<int64_t> shape;  // PyTorch shape, row-major
  std::size_t offset = 0;      // first element in the flat buffer
  std::size_t size = 0;        // number of elements
};

class TensorList {
 public:
  // Appends a tensor and returns its offset in the flat buffer.
  std::size_t add(std::string name, std::vector<int64_t> shape);
  const std::vector<TensorSpec>& specs() const { return specs_; }
  std::size_t total() const { return total_; }
  // nullptr when absent.
  const TensorSpec* find(std::string_view name) const;

 private:
  std::vector<TensorSpec> specs_;
  std::size_t total_ = 0;
};

std::string shape_string(const std::vector<int64_t>& shape);  // "[3, 4]"

// Offsets of one layer's tensors; the same layout indexes parameters and gradients.
struct LinearLayout {
  std::size_t w = 0, b = 0;  // w [out, in], b [out]
  int in = 0, out = 0;
};
struct EmbeddingLayout {
  std::size_t w = 0;  // [vocab, dim]
  int vocab = 0, dim = 0;
};
struct LayerNormLayout {
  std::size_t g = 0, b = 0;  // weight [dim], bias [dim]
  int dim = 0;
};
// torch.nn.MultiheadAttention: packed in-projection (rows q | k | v), out projection.
struct AttentionLayout {
  std::size_t in_w = 0, in_b = 0;    // in_proj_weight [3d, d], in_proj_bias [3d]
  std::size_t out_w = 0, out_b = 0;  // out_proj.weight [d, d], out_proj.bias [d]
  int d = 0, heads = 0;
  // Views of the packed in-projection: rows [0, d) are q, [d, 2d) k, [2d, 3d) v.
  LinearLayout qkv() const { return {in_w, in_b, d, 3 * d}; }
  LinearLayout q() const { return {in_w, in_b, d, d}; }
  LinearLayout kv() const {
    return {in_w + static_cast<std::size_t>(d) * d, in_b + static_cast<std::size_t>(d), d, 2 * d};
  }
  LinearLayout out() const { return {out_w, out_b, d, d}; }
  // Head h's rows of the k and of the v projection, W [d / heads, d] with their biases: the
  // weights a cross-attention folded onto its queries applies per head (attention.h).
  LinearLayout k_head(int h) const { return head_rows(1, h); }
  LinearLayout v_head(int h) const { return head_rows(2, h); }

 private:
  LinearLayout head_rows(int part, int h) const {
    const int dh = d / heads;
    const std::size_t row = static_cast<std::size_t>(part) * d + static_cast<std::size_t>(h) * dh;
    return {in_w + row * d, in_b + row, d, dh};
  }
};
struct EncoderLayerLayout {  // torch.nn.TransformerEncoderLayer, post-norm
  AttentionLayout self_attn;
  LinearLayout linear1, linear2;  // d -> ff -> d
  LayerNormLayout norm1, norm2;
};
struct DecoderLayerLayout {               // torch.nn.TransformerDecoderLayer, post-norm
  AttentionLayout self_attn, cross_attn;  // cross_attn is PyTorch's "multihead_attn"
  LinearLayout linear1, linear2;
  LayerNormLayout norm1, norm2, norm3;
};

LinearLayout add_linear(TensorList& t, const std::string& prefix, int in, int out);
EmbeddingLayout add_embedding(TensorList& t, const std::string& prefix, int vocab, int dim);
LayerNormLayout add_layernorm(TensorList& t, const std::string& prefix, int dim);
AttentionLayout add_attention(TensorList& t, const std::string& prefix, int d, int heads);
EncoderLayerLayout add_encoder_layer(TensorList& t, const std::string& prefix, int d, int heads,
                                     int ff);
DecoderLayerLayout add_decoder_layer(TensorList& t, const std::string& prefix, int d, int heads,
                                     int ff);

// The one message shape of every model config's validate(): throws std::invalid_argument
// "<config> config: <field> = <value> <what>" unless ok.
void require_field(bool ok, const char* config, const char* field, int value, const char* what);

}  // namespace anymorph::policy
