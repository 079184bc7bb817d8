// The AnyMorph actor and token critic (docs/method.md, Actor and Token critic).
//
//   obs tokens  [E_obs(id_i) ; phi(s_i)]                 -> obs_proj -> obs_norm -> encoder -> mem
//   act tokens  [E_act(id_j)]  (critic: [E_act ; phi(a_j)]) -> act_proj -> act_norm -> decoder(mem)
//   head        Linear([E_act(id_j) ; dec_out_j]) -> 1;  actor: tanh
//
// Usage (the RL learner):
//   Model<float> actor(ModelConfig::paper(), Kind::Actor);  actor.init(seed);
//   Workspace<float> ws;                                      // reused: no steady-state allocation
//   actor.forward(ws, {obs_ids, act_ids, state, nullptr, B}, action);       // action [B, N_A]
//   actor.zero_grad();
//   actor.backward(ws, d_action, {});                         // grads() += d(sum(action*d_action))
//   critic.forward(cws, {obs_ids, act_ids, state, action, B}, q);           // q [B, N_A]
//   critic.backward(cws, dq, {.param_grads = false, .d_action = da});       // actor update: only
//       // d(action); skips every weight gradient and the whole encoder backward.
// A backward uses the workspace of the latest forward of the same model. Parameters and gradients
// are each one contiguous buffer laid out by layout().tensors (PyTorch names and shapes).
// Threads: omp_get_max_threads() of the caller. Batches of at least 2 samples per thread are
// sliced over the threads; a smaller batch's forward is shared by the threads row by row (Team,
// slices.h), its backward runs on the calling thread; calls from inside a parallel region
// (e.g. one environment per thread) run on the calling thread alone. Same thread count, same
// numbers.
#pragma once
#include <atomic>
#include <cstdint>
#include <mutex>
#include <span>
#include <string>
#include <vector>

#include "policy/exec/slices.h"
#include "policy/nn/params.h"
#include "policy/nn/transformer.h"

namespace anymorph::policy {

enum class Kind { Actor, Critic };
const char* kind_name(Kind k);  // "actor" / "critic"

struct ModelConfig {
  int V_obs = 4096;   // observation-token vocabulary (rows of E_obs)
  int V_act = 512;    // motor-token vocabulary (rows of E_act)
  int D = 32;         // token embedding width
  int M = 96;         // phi features per scalar (even, >= 4)
  int d_model = 128;  // transformer width
  int heads = 2;      // attention heads (divide d_model)
  int ff = 256;       // feed-forward width
  int layers = 3;     // encoder layers = decoder layers
  // Critic only: top phi frequency of the action features (rad per unit of action). The paper's
  // 1000 makes dQ/da, the actor's only signal, oscillate with the action; a few rad keeps it
  // smooth.
  double act_k_max = 1000;
  // Top phi frequency of the observation features (the paper's 1000): above a few rad per unit,
  // a feature changes sign between nearby states and the first layers must learn to ignore it.
  double obs_k_max = 1000;

  template <class Self, class Visit>
  static void fields(Self& c, Visit&& v) {
    v("V_obs", c.V_obs), v("V_act", c.V_act), v("D", c.D), v("M", c.M), v("d", c.d_model);
    v("heads", c.heads), v("ff", c.ff), v("layers", c.layers), v("act_k_max", c.act_k_max);
    v("obs_k_max", c.obs_k_max);
  }

  // The paper's sizes (Table "model hyperparameters").
  static ModelConfig paper() { return {}; }
  // CPU-scale RL (the main job, the learning benchmark): D 16, M 32, d 32, 2 heads, ff 64, 1+1
  // layers. The encoder's self-attention over every sensor dominates an update and scales with d
  // and depth, so this size makes TD3 affordable on two cores while keeping every part of the
  // architecture: token embeddings, phi over 0.1 ... 1000 (16 frequencies), encoder,
  // cross-attending decoder, head.
  static ModelConfig small() { return {4096, 512, 16, 32, 32, 2, 64, 1}; }
  // Between the two, for the capacity question of docs/defaults.md: small's tokens and phi,
  // twice its width (d 64, ff 128) and 2+2 layers.
  static ModelConfig medium() { return {4096, 512, 16, 32, 64, 2, 128, 2}; }
  void validate() const;  // throws std::invalid_argument naming the bad field
  bool operator==(const ModelConfig&) const = default;
};

// Offsets of every tensor, built once from (config, kind); names are PyTorch's state_dict names.
struct ModelLayout {
  ModelLayout(const ModelConfig& cfg, Kind kind);
  ModelConfig cfg;
  Kind kind;
  TensorList tensors;
  EmbeddingLayout obs_embedding, act_embedding;
  LinearLayout obs_proj, act_proj;
  LayerNormLayout obs_norm, act_norm;
  std::vector<EncoderLayerLayout> encoder;
  LayerNormLayout encoder_norm;
  std::vector<DecoderLayerLayout> decoder;
  LayerNormLayout decoder_norm;
  LinearLayout head;
};

template <class T>
struct Inputs {
  std::span<const int64_t> obs_ids;  // [N_S] observation tokens (shared by the batch)
  std::span<const int64_t> act_ids;  // [N_A] motor tokens
  const T* state = nullptr;          // [B, N_S]
  const T* action = nullptr;         // [B, N_A], critic only
  int batch = 0;                     // B
};

template <class T>
struct BackwardRequest {
  bool param_grads = true;  // accumulate d/dtheta into Model::grads()
  T* d_state = nullptr;     // [B, N_S] accumulated (+=) when not null
  T* d_action = nullptr;    // [B, N_A] accumulated (+=) when not null; critic only
};
// req restricted to the batch slice starting at sample b0 (its rows of d_state and d_action).
template <class T>
BackwardRequest<T> slice_request(BackwardRequest<T> req, std::size_t b0, std::size_t Ns,
                                 std::size_t Na) {
  if (req.d_state) req.d_state += b0 * Ns;
  if (req.d_action) req.d_action += b0 * Na;
  return req;
}

// Everything one forward over a slice of the batch computes and its backward reads, plus backward
// scratch. Buffers grow to the largest (B, N_S, N_A) seen and are then reused.
template <class T>
struct Pass {
  int B = 0, Ns = 0, Na = 0;
  std::vector<int64_t> obs_ids, act_ids;  // [N_S], [N_A]
  Buffer<T> xo;                           // [B*N_S, D+M] encoder input rows
  Buffer<T> src0, src, src_m, src_s;      // obs_proj out, obs_norm out [B*N_S, d]; mean, rstd
  EncoderCache<T> enc;                    // enc.out [B*N_S, d] is the memory
  Buffer<T> xa;                           // [B*N_A, D (+M)]
  Buffer<T> tgt0, tgt, tgt_m, tgt_s;      // act_proj out, act_norm out [B*N_A, d]
  DecoderCache<T> dec;
  Buffer<T> hin;  // [B*N_A, D+d] head input
  Buffer<T> z;    // [B*N_A] head output (before tanh)
  Buffer<T> out;  // [B*N_A] model output
  // backward scratch
  LayerScratch<T> scratch;
  Buffer<T> dz, dhin, dtgt, dtgt0, dxa, dmem, dsrc, dsrc0, dxo;
};

// The state of one model's latest forward. With several OpenMP threads and batch >= 2*threads
// the batch is cut into one slice per thread, each run through the whole network by its thread
// with single-threaded GEMMs (samples are independent; one synchronisation per pass instead of
// one per GEMM). Parameter gradients of slice c > 0 go to a private buffer and are added to the
// model's gradients in slice order: results depend on the thread count, never on timing.
template <class T>
struct Workspace {
  int B = 0;
  BatchSlices<T> slices;
  // A team's rows (batches too small to slice), adapted pass to pass (float with our AVX-512
  // kernels; elsewhere equal shares).
  TeamSplit split;
  StageChoice decoder;         // whether such a team shares a decoder of few rows (rows_pass)
  std::vector<Pass<T>> parts;  // [slices]
};

// Model<float>'s weight matrices packed for its products (gemm.h PackedWeights): W^T rebuilt by
// the first forward after the weights change, W by the first backward. Forwards may run
// concurrently (one environment per thread): the rebuild is serialised, and a forward sees only
// complete panels. A copy of a model packs its own.
struct WeightPanelCache {
  std::mutex mu;
  // the Model::version_ the W^T and the W panels were packed from
  std::atomic<uint64_t> version{~uint64_t(0)}, version_w{~uint64_t(0)};
  PackedWeights panels;
  WeightPanelCache() = default;
  WeightPanelCache(const WeightPanelCache&) {}
  WeightPanelCache& operator=(const WeightPanelCache&) {
    version = ~uint64_t(0);
    version_w = ~uint64_t(0);
    return *this;
  }
};

template <class T>
class Model {
 public:
  Model(const ModelConfig& cfg, Kind kind);

  const ModelLayout& layout() const { return layout_; }
  const ModelConfig& config() const { return layout_.cfg; }
  Kind kind() const { return layout_.kind; }
  const TensorList& tensors() const { return layout_.tensors; }

  // Non-const access counts as a change of the weights (the next forward repacks them, as
  // PyTorch's in-place version counters do): write through a span taken after the latest forward.
  std::span<T> params() {
    ++version_;
    return params_;
  }
  std::span<const T> params() const { return params_; }
  std::span<T> grads() { return grads_; }
  std::span<const T> grads() const { return grads_; }
  // The named tensor's values (throws std::out_of_range for an unknown name).
  std::span<T> param(std::string_view name);
  std::span<const T> param(std::string_view name) const;
  void zero_grad();

  // PyTorch's default initialisation (nn.Embedding N(0,1); nn.Linear U(+-1/sqrt(in));
  // nn.Transformer xavier_uniform on every matrix, in/out-projection biases 0; LayerNorm 1/0; head
  // U(+-3e-3), 0).
  void init(uint64_t seed);
  void copy_params_from(const Model& other);  // same config and kind required
  // How float products round (gemm.h: `highest` float, `medium` bfloat16 operands with float
  // accumulation); a run-time choice, not part of the weights. Double ignores it.
  MatmulPrecision matmul_precision() const { return matmul_; }
  void set_matmul_precision(MatmulPrecision p) {
    matmul_ = p;
    ++version_;  // the panels' format
  }

  // out [B, N_A]: tanh actions (actor) or per-motor Q values (critic). Throws on bad ids/sizes.
  void forward(Workspace<T>& ws, const Inputs<T>& in, T* out) const;
  // Backward of the latest forward on ws, given dout = d(loss)/d(out) [B, N_A].
  void backward(Workspace<T>& ws, const T* dout, const BackwardRequest<T>& req);
  // The last decoder layer's cross-attention averaged over heads, [B, N_A, N_S], of ws's forward.
  void cross_attention_last(const Workspace<T>& ws, T* out) const;

 private:
  // Validates the inputs, then (batch > 0) sizes ws and computes.
  void forward_pass(Matmul mm, Pass<T>& ws, const Inputs<T>& in, T* out) const;
  void size_pass(Pass<T>& ws, const Inputs<T>& in) const;  // every buffer the forward writes
  // The forward on a sized pass; a team shares it by rows.
  void rows_pass(Matmul mm, Pass<T>& ws, const Inputs<T>& in, T* out, const Team& team) const;
  // f(LinearLayout) for every weight matrix the products read.
  template <class F>
  void for_each_linear(F&& f) const;
  // The products' precision and, for float, the packed weights (rebuilt if stale): W^T for a
  // forward, W too for a backward (its input gradients).
  Matmul packed_matmul(bool backward) const;
  void backward_pass(Matmul mm, Pass<T>& ws, const T* dout, const BackwardRequest<T>& req,
                     T* dP) const;

  ModelLayout layout_;
  Buffer<T> params_, grads_;
  MatmulPrecision matmul_ = MatmulPrecision::highest;
  uint64_t version_ = 0;  // counts changes of params_ and matmul_
  mutable WeightPanelCache panels_;
};

extern template class Model<float>;
extern template class Model<double>;

}  // namespace anymorph::policy
