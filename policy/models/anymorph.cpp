#include "policy/models/anymorph.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <type_traits>

#include "core/rng.h"
#include "policy/nn/embedding.h"
#include "policy/nn/features.h"

namespace anymorph::policy {

namespace {
// Sets this thread's OpenMP team size to 1 for its lifetime (the ICV is per thread: other
// threads and the caller's setting afterwards are unaffected).
class SerialGuard {
 public:
  SerialGuard() : saved_(omp_get_max_threads()) { omp_set_num_threads(1); }
  ~SerialGuard() { omp_set_num_threads(saved_); }
  SerialGuard(const SerialGuard&) = delete;
  SerialGuard& operator=(const SerialGuard&) = delete;

 private:
  int saved_;
};

// A team's decoder rows (B samples of N_A motors) number fewer than the float kernel's block (6
// rows at 64 columns) per thread: cut among the threads, each would run its products on a part
// of the kernel's rows while streaming every decoder weight.
constexpr bool few_decoder_rows(int B, int Na, int nt) {
  return nt > 1 && B * Na < 6 * nt;
}
}  // namespace

const char* kind_name(Kind k) {
  return k == Kind::Actor ? "actor" : "critic";
}

void ModelConfig::validate() const {
  auto need = [](bool ok, const char* field, int v, const char* what) {
    require_field(ok, "model", field, v, what);
  };
  need(V_obs > 0, "V_obs", V_obs, "must be positive");
  need(V_act > 0, "V_act", V_act, "must be positive");
  need(D > 0, "D", D, "must be positive");
  need(M >= 4 && M % 2 == 0 && M <= kMaxPhiFeatures, "M", M, "must be even and in [4, 1024]");
  need(d_model > 0, "d_model", d_model, "must be positive");
  need(heads > 0 && d_model % std::max(heads, 1) == 0, "heads", heads,
       "must be positive and divide d_model");
  need(ff > 0, "ff", ff, "must be positive");
  need(layers > 0, "layers", layers, "must be positive");
  if (!(act_k_max > kPhiMinFrequency) || !std::isfinite(act_k_max))
    throw std::invalid_argument("model: act_k_max = " + std::to_string(act_k_max) +
                                " must be finite and above 0.1");
  if (!(obs_k_max > kPhiMinFrequency) || !std::isfinite(obs_k_max))
    throw std::invalid_argument("model: obs_k_max = " + std::to_string(obs_k_max) +
                                " must be finite and above 0.1");
}

ModelLayout::ModelLayout(const ModelConfig& c, Kind k) : cfg(c), kind(k) {
  cfg.validate();
  const int d = cfg.d_model;
  // Registration order = PyTorch's state_dict order.
  obs_embedding = add_embedding(tensors, "obs_embedding", cfg.V_obs, cfg.D);
  act_embedding = add_embedding(tensors, "act_embedding", cfg.V_act, cfg.D);
  obs_proj = add_linear(tensors, "obs_proj", cfg.D + cfg.M, d);
  act_proj = add_linear(tensors, "act_proj", cfg.D + (kind == Kind::Critic ? cfg.M : 0), d);
  obs_norm = add_layernorm(tensors, "obs_norm", d);
  act_norm = add_layernorm(tensors, "act_norm", d);
  for (int l = 0; l < cfg.layers; ++l)
    encoder.push_back(add_encoder_layer(tensors, "transformer.encoder.layers." + std::to_string(l),
                                        d, cfg.heads, cfg.ff));
  encoder_norm = add_layernorm(tensors, "transformer.encoder.norm", d);
  for (int l = 0; l < cfg.layers; ++l)
    decoder.push_back(add_decoder_layer(tensors, "transformer.decoder.layers." + std::to_string(l),
                                        d, cfg.heads, cfg.ff));
  decoder_norm = add_layernorm(tensors, "transformer.decoder.norm", d);
  head = add_linear(tensors, "head", cfg.D + d, 1);
}

template <class T>
Model<T>::Model(const ModelConfig& cfg, Kind kind)
    : layout_(cfg, kind), params_(layout_.tensors.total()), grads_(layout_.tensors.total()) {}

namespace {
const TensorSpec& find_tensor(const TensorList& t, std::string_view name) {
  const TensorSpec* s = t.find(name);
  if (!s) throw std::out_of_range("model has no tensor named " + std::string(name));
  return *s;
}
}  // namespace

template <class T>
std::span<T> Model<T>::param(std::string_view name) {
  const TensorSpec& s = find_tensor(layout_.tensors, name);
  return params().subspan(s.offset, s.size);
}
template <class T>
std::span<const T> Model<T>::param(std::string_view name) const {
  const TensorSpec& s = find_tensor(layout_.tensors, name);
  return params().subspan(s.offset, s.size);
}

template <class T>
void Model<T>::zero_grad() {
  std::fill(grads_.begin(), grads_.end(), T(0));
}

template <class T>
void Model<T>::copy_params_from(const Model& other) {
  if (!(other.config() == config()) || other.kind() != kind())
    throw std::invalid_argument("copy_params_from: models differ in config or kind");
  params_ = other.params_;
  ++version_;
}

template <class T>
void Model<T>::init(uint64_t seed) {
  core::Rng rng(seed);
  T* P = params().data();
  auto uniform = [&](std::size_t off, std::size_t n, double bound) {
    for (std::size_t i = 0; i < n; ++i) P[off + i] = static_cast<T>(rng.uniform(-bound, bound));
  };
  auto fill = [&](std::size_t off, std::size_t n, double v) {
    std::fill(P + off, P + off + n, static_cast<T>(v));
  };
  auto linear_default = [&](const LinearLayout& l) {  // kaiming_uniform(a=sqrt 5) = U(+-1/sqrt in)
    const double bound = 1.0 / std::sqrt(static_cast<double>(l.in));
    uniform(l.w, static_cast<std::size_t>(l.out) * l.in, bound);
    uniform(l.b, l.out, bound);
  };
  auto xavier = [&](std::size_t off, int rows, int cols) {  // fan_out = rows, fan_in = cols
    uniform(off, static_cast<std::size_t>(rows) * cols, std::sqrt(6.0 / (rows + cols)));
  };
  auto norm = [&](const LayerNormLayout& l) {
    fill(l.g, l.dim, 1.0);
    fill(l.b, l.dim, 0.0);
  };
  auto attention = [&](const AttentionLayout& a) {
    xavier(a.in_w, 3 * a.d, a.d);
    fill(a.in_b, 3 * a.d, 0.0);
    xavier(a.out_w, a.d, a.d);
    fill(a.out_b, a.d, 0.0);
  };
  // nn.Transformer re-initialises every matrix it owns with xavier_uniform; vectors keep their
  // module defaults (Linear bias U(+-1/sqrt in)).
  auto ffn = [&](const LinearLayout& l1, const LinearLayout& l2) {
    linear_default(l1);
    linear_default(l2);
    xavier(l1.w, l1.out, l1.in);
    xavier(l2.w, l2.out, l2.in);
  };
  const ModelLayout& L = layout_;
  for (const EmbeddingLayout& e : {L.obs_embedding, L.act_embedding})
    for (std::size_t i = 0; i < static_cast<std::size_t>(e.vocab) * e.dim; ++i)
      P[e.w + i] = static_cast<T>(rng.normal());
  linear_default(L.obs_proj);
  linear_default(L.act_proj);
  norm(L.obs_norm);
  norm(L.act_norm);
  for (const auto& e : L.encoder) {
    attention(e.self_attn);
    ffn(e.linear1, e.linear2);
    norm(e.norm1);
    norm(e.norm2);
  }
  norm(L.encoder_norm);
  for (const auto& e : L.decoder) {
    attention(e.self_attn);
    attention(e.cross_attn);
    ffn(e.linear1, e.linear2);
    norm(e.norm1);
    norm(e.norm2);
    norm(e.norm3);
  }
  norm(L.decoder_norm);
  uniform(L.head.w, static_cast<std::size_t>(L.head.in), 3e-3);
  fill(L.head.b, 1, 0.0);
}

template <class T>
void Model<T>::forward(Workspace<T>& ws, const Inputs<T>& in, T* out) const {
  const int B = in.batch;
  if (B <= 0) throw std::invalid_argument("forward: batch must be positive");
  ws.B = 0;  // a forward that throws leaves no pass for backward to misuse
  ws.slices.plan(B);
  ws.parts.resize(ws.slices.count());
  // Validate once, outside the parallel region (exceptions must not cross it).
  const Matmul mm{matmul_};
  forward_pass(mm, ws.parts[0], {in.obs_ids, in.act_ids, in.state, in.action, 0}, out);
  const Matmul packed = packed_matmul(false);
  const int threads = omp_in_parallel() ? 1 : omp_get_max_threads();
  if (ws.slices.count() == 1 && threads > 1) {
    // Too few samples to slice: the threads share the one pass by rows (slices.h Team).
    Pass<T>& pass = ws.parts[0];
    size_pass(pass, in);
    // The cuts adapt only where a product's bits do not depend on its row count (our kernels;
    // Eigen's blocking does), so that results never depend on timing. With Eigen's products a
    // decoder of few rows stays with thread 0 for the same reason.
    constexpr bool adapt = std::is_same_v<T, float> && float_kernel_available();
    const bool few_rows = few_decoder_rows(B, static_cast<int>(in.act_ids.size()), threads);
    run_team<adapt>(threads, few_rows, ws.split, ws.decoder,
                    [&](const Team& team) { rows_pass(packed, pass, in, out, team); });
    ws.B = B;
    return;
  }
  const std::size_t Ns = in.obs_ids.size(), Na = in.act_ids.size();
  ws.slices.run([&](int c, int b0, int n) {
    forward_pass(
        packed, ws.parts[c],
        {in.obs_ids, in.act_ids, in.state + b0 * Ns, in.action ? in.action + b0 * Na : nullptr, n},
        out + b0 * Na);
  });
  ws.B = B;
}

template <class T>
void Model<T>::backward(Workspace<T>& ws, const T* dout, const BackwardRequest<T>& req) {
  if (ws.B == 0 || ws.parts.empty())
    throw std::logic_error("backward: no forward pass on this workspace");
  if (req.d_action && kind() != Kind::Critic)
    throw std::invalid_argument("backward: only the critic has d_action");
  T* dP = req.param_grads ? grads_.data() : nullptr;
  const Matmul packed = packed_matmul(true);
  if (ws.slices.count() == 1) {
    const SerialGuard serial;
    backward_pass(packed, ws.parts[0], dout, req, dP);
    return;
  }
  const std::size_t Ns = ws.parts[0].Ns, Na = ws.parts[0].Na;
  ws.slices.run_backward(dP, grads_.size(), [&](int c, int b0, T* dPc) {
    backward_pass(packed, ws.parts[c], dout + b0 * Na, slice_request(req, b0, Ns, Na), dPc);
  });
}

template <class T>
template <class Pack>
void Model<T>::for_each_linear(Pack&& add) const {
  const ModelLayout& L = layout_;
  add(L.obs_proj);
  add(L.act_proj);
  for (const EncoderLayerLayout& e : L.encoder) {
    add(e.self_attn.qkv());
    add(e.self_attn.out());
    add(e.linear1);
    add(e.linear2);
  }
  for (const DecoderLayerLayout& e : L.decoder) {
    add(e.self_attn.qkv());
    add(e.self_attn.out());
    add(e.cross_attn.q());
    add(e.cross_attn.kv());
    for (int h = 0; h < e.cross_attn.heads; ++h) add(e.cross_attn.v_head(h));  // folded
    add(e.cross_attn.out());
    add(e.linear1);
    add(e.linear2);
  }
  add(L.head);
}

template <class T>
Matmul Model<T>::packed_matmul(bool backward) const {
  if constexpr (!std::is_same_v<T, float>) {
    (void)backward;
    return {matmul_};
  } else {
    // The forward's panels (W^T), and for a backward those of W too. Each set is rebuilt once
    // per change of the weights.
    auto refresh = [&](std::atomic<uint64_t>& version, bool plain) {
      if (version.load(std::memory_order_acquire) == version_) return;
      const std::lock_guard<std::mutex> lock(panels_.mu);
      if (version.load(std::memory_order_relaxed) == version_) return;
      PackedWeights& w = panels_.panels;
      const T* P = params_.data();
      for_each_linear([&](const LinearLayout& l) {
        if (plain)
          w.pack_w(matmul_, P, l.w, l.in, l.out);
        else
          w.pack(matmul_, P, l.w, l.in, l.out);
      });
      version.store(version_, std::memory_order_release);
    };
    refresh(panels_.version, false);
    if (backward) refresh(panels_.version_w, true);
    return {matmul_, &panels_.panels};
  }
}

template <class T>
void Model<T>::forward_pass(Matmul mm, Pass<T>& ws, const Inputs<T>& in, T* out) const {
  const ModelConfig& c = layout_.cfg;
  const bool critic = layout_.kind == Kind::Critic;
  const int Ns = static_cast<int>(in.obs_ids.size()), Na = static_cast<int>(in.act_ids.size());
  if (Ns <= 0 || Na <= 0)
    throw std::invalid_argument("forward: need at least one obs and act token");
  if (!in.state) throw std::invalid_argument("forward: state is missing");
  if (critic && !in.action) throw std::invalid_argument("forward: the critic needs the action");
  check_ids(in.obs_ids.data(), Ns, c.V_obs, "obs_ids");
  check_ids(in.act_ids.data(), Na, c.V_act, "act_ids");
  if (in.batch == 0) return;  // validation only
  size_pass(ws, in);
  rows_pass(mm, ws, in, out, Team{});
}

template <class T>
void Model<T>::size_pass(Pass<T>& ws, const Inputs<T>& in) const {
  const ModelLayout& L = layout_;
  const ModelConfig& c = L.cfg;
  const int B = in.batch, Ns = static_cast<int>(in.obs_ids.size()),
            Na = static_cast<int>(in.act_ids.size());
  const std::size_t Rs = static_cast<std::size_t>(B) * Ns, Ra = static_cast<std::size_t>(B) * Na;
  const int d = c.d_model;
  ws.B = B;
  ws.Ns = Ns;
  ws.Na = Na;
  ws.obs_ids.assign(in.obs_ids.begin(), in.obs_ids.end());
  ws.act_ids.assign(in.act_ids.begin(), in.act_ids.end());
  ws.xo.resize(Rs * (c.D + c.M));
  for (Buffer<T>* b : {&ws.src0, &ws.src}) b->resize(Rs * d);
  for (Buffer<T>* b : {&ws.src_m, &ws.src_s}) b->resize(Rs);
  encoder_size(ws.enc, L.encoder, B, Ns);
  ws.xa.resize(Ra * L.act_proj.in);
  for (Buffer<T>* b : {&ws.tgt0, &ws.tgt}) b->resize(Ra * d);
  for (Buffer<T>* b : {&ws.tgt_m, &ws.tgt_s, &ws.z, &ws.out}) b->resize(Ra);
  decoder_size(ws.dec, L.decoder, B, Na, Ns, matmul_);
  ws.hin.resize(Ra * (c.D + d));
}

template <class T>
void Model<T>::rows_pass(Matmul mm, Pass<T>& ws, const Inputs<T>& in, T* out,
                         const Team& team_in) const {
  const ModelLayout& L = layout_;
  const ModelConfig& c = L.cfg;
  const bool critic = L.kind == Kind::Critic;
  const T* P = params_.data();
  const int B = ws.B, Ns = ws.Ns, Na = ws.Na, d = c.d_model, D = c.D, M = c.M;
  const int64_t* obs_ids = ws.obs_ids.data();
  const int64_t* act_ids = ws.act_ids.data();

  // encoder input: [E_obs(id) ; phi(s)] -> obs_proj -> obs_norm
  const int wo = D + M;
  team_in.rows(B, Ns, [&](std::size_t r, int n) {
    T* xo = ws.xo.data() + r * wo;
    embedding_rows(ws.xo.data(), wo, obs_ids, Ns, r, n, P, L.obs_embedding);
    phi_forward(xo + D, wo, in.state + r, n, M, c.obs_k_max);
    linear_forward(mm, ws.src0.data() + r * d, xo, P, L.obs_proj, n);
    layernorm_forward(ws.src.data() + r * d, ws.src_m.data() + r, ws.src_s.data() + r,
                      ws.src0.data() + r * d, P, L.obs_norm, n);
  });
  encoder_rows(mm, ws.enc, ws.src.data(), P, L.encoder, L.encoder_norm, team_in);

  // Every decoder row reads the whole memory. A decoder of few rows (a cheetah's 6 motors at
  // batch 1) the team may leave to thread 0 (Team::share_decoder, chosen by timing in forward).
  team_in.sync();
  if (team_in.t == 0 && team_in.nt > 1 && team_in.decoder_start)
    *team_in.decoder_start = std::chrono::steady_clock::now();
  if (!team_in.share_decoder && team_in.t != 0) return;
  const Team team = team_in.share_decoder ? team_in : Team{};

  // decoder input: E_act(id) (critic: [E_act ; phi(a)]) -> act_proj -> act_norm
  const int wa = L.act_proj.in;
  team.rows(B, Na, [&](std::size_t r, int n) {
    T* xa = ws.xa.data() + r * wa;
    embedding_rows(ws.xa.data(), wa, act_ids, Na, r, n, P, L.act_embedding);
    if (critic) phi_forward(xa + D, wa, in.action + r, n, M, c.act_k_max);
    linear_forward(mm, ws.tgt0.data() + r * d, xa, P, L.act_proj, n);
    layernorm_forward(ws.tgt.data() + r * d, ws.tgt_m.data() + r, ws.tgt_s.data() + r,
                      ws.tgt0.data() + r * d, P, L.act_norm, n);
  });
  decoder_rows(mm, ws.dec, ws.tgt.data(), ws.enc.out.data(), P, L.decoder, L.decoder_norm, team);

  // head: Linear([E_act(id) ; dec_out]) -> 1 (actor: tanh)
  const int wh = D + d;
  team.rows(B, Na, [&](std::size_t r, int n) {
    embedding_rows(ws.hin.data(), wh, act_ids, Na, r, n, P, L.act_embedding);
    for (std::size_t i = r; i < r + n; ++i)
      std::memcpy(ws.hin.data() + i * wh + D, ws.dec.out.data() + i * d, sizeof(T) * d);
    linear_forward(mm, ws.z.data() + r, ws.hin.data() + r * wh, P, L.head, n);
    if (critic)
      std::copy(ws.z.data() + r, ws.z.data() + r + n, ws.out.data() + r);
    else
      tanh_forward(ws.out.data() + r, ws.z.data() + r, n);
    std::copy(ws.out.data() + r, ws.out.data() + r + n, out + r);
  });
}

template <class T>
void Model<T>::backward_pass(Matmul mm, Pass<T>& ws, const T* dout, const BackwardRequest<T>& req,
                             T* dP) const {
  const ModelLayout& L = layout_;
  const ModelConfig& c = L.cfg;
  const bool critic = L.kind == Kind::Critic;
  const T* P = params_.data();
  const int B = ws.B, Ns = ws.Ns, Na = ws.Na, d = c.d_model, D = c.D, M = c.M;
  const int Rs = B * Ns, Ra = B * Na;
  // The encoder's backward is needed only for its parameters or for d(state); the critic's
  // d(action) path stops at the decoder.
  const bool need_encoder = dP != nullptr || req.d_state != nullptr;

  ws.dz.resize(Ra);
  if (critic)
    std::copy(dout, dout + Ra, ws.dz.begin());
  else {
    std::fill(ws.dz.begin(), ws.dz.end(), T(0));
    tanh_backward(ws.dz.data(), dout, ws.out.data(), Ra);
  }
  const int wh = D + d;
  detail::zero_resize(ws.dhin, static_cast<std::size_t>(Ra) * wh);
  linear_backward(mm, ws.dhin.data(), dP, ws.dz.data(), ws.hin.data(), P, L.head, Ra);
  if (dP) embedding_backward(dP, ws.dhin.data(), wh, ws.act_ids.data(), Na, B, L.act_embedding);
  // d(dec_out) is the head input's gradient past the embedding columns.
  ws.dtgt.resize(static_cast<std::size_t>(Ra) * d);
  for (int r = 0; r < Ra; ++r)
    std::memcpy(ws.dtgt.data() + static_cast<std::size_t>(r) * d,
                ws.dhin.data() + static_cast<std::size_t>(r) * wh + D, sizeof(T) * d);

  detail::zero_resize(ws.dtgt0, static_cast<std::size_t>(Ra) * d);  // d(act_norm out)
  T* dmem = nullptr;
  if (need_encoder) {
    detail::zero_resize(ws.dmem, static_cast<std::size_t>(Rs) * d);
    dmem = ws.dmem.data();
  }
  decoder_backward(mm, ws.dtgt0.data(), dmem, dP, ws.dtgt.data(), ws.dec, ws.tgt.data(),
                   ws.enc.out.data(), P, L.decoder, L.decoder_norm, ws.scratch);
  // act_norm, act_proj
  detail::zero_resize(ws.dtgt, static_cast<std::size_t>(Ra) * d);
  layernorm_backward(ws.dtgt.data(), dP, ws.dtgt0.data(), ws.tgt0.data(), ws.tgt_m.data(),
                     ws.tgt_s.data(), P, L.act_norm, Ra);
  const int wa = L.act_proj.in;
  const bool need_dxa = dP != nullptr || req.d_action != nullptr;
  if (need_dxa) {
    detail::zero_resize(ws.dxa, static_cast<std::size_t>(Ra) * wa);
    linear_backward(mm, ws.dxa.data(), dP, ws.dtgt.data(), ws.xa.data(), P, L.act_proj, Ra);
    if (dP) embedding_backward(dP, ws.dxa.data(), wa, ws.act_ids.data(), Na, B, L.act_embedding);
    if (req.d_action)
      phi_backward(req.d_action, ws.dxa.data() + D, wa, ws.xa.data() + D, wa, Ra, M, c.act_k_max);
  }
  if (!need_encoder) return;

  // Fresh buffers below are overwritten by their first writer, not zeroed.
  ws.dsrc.resize(static_cast<std::size_t>(Rs) * d);
  encoder_backward(mm, ws.dsrc.data(), dP, ws.dmem.data(), ws.enc, ws.src.data(), P, L.encoder,
                   L.encoder_norm, ws.scratch, false);
  ws.dsrc0.resize(static_cast<std::size_t>(Rs) * d);
  layernorm_backward(ws.dsrc0.data(), dP, ws.dsrc.data(), ws.src0.data(), ws.src_m.data(),
                     ws.src_s.data(), P, L.obs_norm, Rs, false);
  const int wo = D + M;
  ws.dxo.resize(static_cast<std::size_t>(Rs) * wo);
  if (req.d_state) {
    linear_backward(mm, ws.dxo.data(), dP, ws.dsrc0.data(), ws.xo.data(), P, L.obs_proj, Rs, false);
  } else {
    // Only the embedding columns of the input gradient are used (the phi columns would be
    // d(state)): dxo[:, :D] = dsrc0 W[:, :D].
    linear_backward(mm, static_cast<T*>(nullptr), dP, ws.dsrc0.data(), ws.xo.data(), P, L.obs_proj,
                    Rs);
    gemm<T>(mm.precision, Rs, D, L.obs_proj.out, T(1), ws.dsrc0.data(), L.obs_proj.out, 1,
            P + L.obs_proj.w, L.obs_proj.in, 1, false, nullptr, ws.dxo.data(), wo);
  }
  if (dP) embedding_backward(dP, ws.dxo.data(), wo, ws.obs_ids.data(), Ns, B, L.obs_embedding);
  if (req.d_state)
    phi_backward(req.d_state, ws.dxo.data() + D, wo, ws.xo.data() + D, wo, Rs, M, c.obs_k_max);
}

template <class T>
void Model<T>::cross_attention_last(const Workspace<T>& ws, T* out) const {
  if (ws.parts.empty() || ws.parts[0].dec.layers.empty())
    throw std::logic_error("cross_attention_last: no forward pass");
  for (const Pass<T>& p : ws.parts) {
    attention_mean_over_heads(out, p.dec.layers.back().ca, layout_.cfg.heads);
    out += static_cast<std::size_t>(p.B) * p.Na * p.Ns;
  }
}

template class Model<float>;
template class Model<double>;

}  // namespace anymorph::policy
