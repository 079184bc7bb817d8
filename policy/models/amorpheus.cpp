#include "policy/models/amorpheus.h"

#include <cmath>
#include <cstring>
#include <stdexcept>

#include "core/rng.h"
#include "morphologies/tokens.h"

namespace anymorph::policy {

void AmorpheusConfig::validate() const {
  auto need = [](bool ok, const char* field, int v, const char* what) {
    require_field(ok, "amorpheus", field, v, what);
  };
  need(in == morph::kObsPerBody, "in", in, "must be 19 (observation values per body)");
  need(d_model > 0, "d_model", d_model, "must be positive");
  need(heads > 0 && d_model % std::max(heads, 1) == 0, "heads", heads,
       "must be positive and divide d_model");
  need(ff > 0, "ff", ff, "must be positive");
  need(layers > 0, "layers", layers, "must be positive");
}

AmorpheusLayout::AmorpheusLayout(const AmorpheusConfig& c, Kind k) : cfg(c), kind(k) {
  cfg.validate();
  in = cfg.in + (kind == Kind::Critic ? 1 : 0);
  const int d = cfg.d_model;
  // Registration order = the authors' module's state_dict order.
  encoder = add_linear(tensors, "encoder", in, d);
  for (int l = 0; l < cfg.layers; ++l)
    layers.push_back(add_encoder_layer(tensors, "transformer_encoder.layers." + std::to_string(l),
                                       d, cfg.heads, cfg.ff));
  norm = add_layernorm(tensors, "transformer_encoder.norm", d);
  decoder = add_linear(tensors, "decoder", d + in, 1);
}

namespace {

// Everything one forward over a slice of the batch computes that its backward reads. Rows are
// samples-major: row i * N_B + b is body b of sample i (transformer.h's layout).
template <class T>
struct AmorpheusPass {
  int B = 0, Nb = 0, Na = 0, Ns = 0;
  std::vector<int> motor_body;  // [N_A]
  Buffer<T> x;                  // [B*N_B, in] per-body inputs
  Buffer<T> e;                  // [B*N_B, d] sqrt(d) * encoder(x): the stack's input
  EncoderCache<T> enc;          // enc.out [B*N_B, d]
  Buffer<T> hin;                // [B*N_B, d + in] decoder input [h ; x]
  Buffer<T> y;                  // [B*N_B] decoder output (actor: after tanh)
  // backward scratch
  LayerScratch<T> scratch;
  Buffer<T> dy, dz, dhin, dh, de, dx;
};

// The batch cut into one slice per thread (slices.h), as the AnyMorph model does.
template <class T>
struct AmorpheusWorkspace final : NetWorkspace {
  int B = 0;
  BatchSlices<T> slices;
  std::vector<AmorpheusPass<T>> parts;  // [slices]
};

template <class T>
void forward_pass(MatmulPrecision mm, AmorpheusPass<T>& ws, const AmorpheusLayout& L, const T* P,
                  const NetInputs<T>& in, T* out);
template <class T>
void backward_pass(MatmulPrecision mm, AmorpheusPass<T>& ws, const AmorpheusLayout& L, const T* P,
                   T* dP, const T* dout, const BackwardRequest<T>& req);

}  // namespace

template <class T>
const std::string& Amorpheus<T>::family() const {
  static const std::string name = "amorpheus";
  return name;
}

template <class T>
std::map<std::string, std::string> Amorpheus<T>::metadata() const {
  std::map<std::string, std::string> md{{"model", "amorpheus"}, {"kind", kind_name(layout_.kind)}};
  write_config_metadata(layout_.cfg, md);
  return md;
}

template <class T>
AmorpheusConfig Amorpheus<T>::config_from_metadata(const std::map<std::string, std::string>& md,
                                                   const std::string& path) {
  return read_config_metadata(md, path, AmorpheusConfig{});
}

template <class T>
void Amorpheus<T>::init(uint64_t seed) {
  core::Rng rng(seed);
  T* P = params_.data();
  auto uniform = [&](std::size_t off, std::size_t n, double bound) {
    for (std::size_t i = 0; i < n; ++i) P[off + i] = static_cast<T>(rng.uniform(-bound, bound));
  };
  auto fill = [&](std::size_t off, std::size_t n, double v) {
    std::fill(P + off, P + off + n, static_cast<T>(v));
  };
  auto linear_default = [&](const LinearLayout& l) {  // nn.Linear: U(+-1/sqrt in)
    const double bound = 1.0 / std::sqrt(static_cast<double>(l.in));
    uniform(l.w, static_cast<std::size_t>(l.out) * l.in, bound);
    uniform(l.b, l.out, bound);
  };
  auto norm = [&](const LayerNormLayout& l) {
    fill(l.g, l.dim, 1.0);
    fill(l.b, l.dim, 0.0);
  };
  const AmorpheusLayout& L = layout_;
  linear_default(L.encoder);
  uniform(L.encoder.w, static_cast<std::size_t>(L.encoder.out) * L.encoder.in, 0.1);
  for (const auto& e : L.layers) {
    const AttentionLayout& a = e.self_attn;
    uniform(a.in_w, static_cast<std::size_t>(3) * a.d * a.d, std::sqrt(6.0 / (4.0 * a.d)));
    fill(a.in_b, 3 * a.d, 0.0);
    uniform(a.out_w, static_cast<std::size_t>(a.d) * a.d, 1.0 / std::sqrt(double(a.d)));
    fill(a.out_b, a.d, 0.0);
    linear_default(e.linear1);
    linear_default(e.linear2);
    norm(e.norm1);
    norm(e.norm2);
  }
  norm(L.norm);
  uniform(L.decoder.w, static_cast<std::size_t>(L.decoder.in), 0.1);
  fill(L.decoder.b, 1, 0.0);
}

template <class T>
std::unique_ptr<NetWorkspace> Amorpheus<T>::make_workspace() const {
  return std::make_unique<AmorpheusWorkspace<T>>();
}

template <class T>
void Amorpheus<T>::forward(NetWorkspace& wsb, const NetInputs<T>& in, T* out) const {
  AmorpheusWorkspace<T>& ws = workspace_as<AmorpheusWorkspace<T>>(wsb, "amorpheus");
  const AmorpheusLayout& L = layout_;
  const int B = in.batch, Nb = static_cast<int>(in.limbs.parent.size()),
            Na = static_cast<int>(in.limbs.motor_body.size());
  ws.B = 0;  // a forward that throws leaves nothing for backward to misuse
  // Validate here, outside the parallel region (exceptions must not cross it).
  if (B <= 0) throw std::invalid_argument("amorpheus forward: batch must be positive");
  if (!in.state) throw std::invalid_argument("amorpheus forward: state is missing");
  if (L.kind == Kind::Critic && !in.action)
    throw std::invalid_argument("amorpheus forward: the critic needs the action");
  const int Ns = morph::kObsPerBody * Nb;
  check_limbs(in.limbs, Ns, Na, "amorpheus");
  const T* P = params_.data();
  const MatmulPrecision mm = this->matmul_precision();
  run_limb_slices(ws, in, out, [&](auto& part, const NetInputs<T>& slice, T* slice_out) {
    forward_pass(mm, part, L, P, slice, slice_out);
  });
}

template <class T>
void Amorpheus<T>::backward(NetWorkspace& wsb, const T* dout, const BackwardRequest<T>& req) {
  AmorpheusWorkspace<T>& ws = workspace_as<AmorpheusWorkspace<T>>(wsb, "amorpheus");
  const T* P = params_.data();
  const MatmulPrecision mm = this->matmul_precision();
  run_limb_slices_backward(
      ws, "amorpheus", this->kind(), std::span<T>(grads_.data(), grads_.size()), dout, req,
      [&](auto& part, T* dP, const T* slice_dout, const BackwardRequest<T>& slice_req) {
        backward_pass(mm, part, layout_, P, dP, slice_dout, slice_req);
      });
}

namespace {

template <class T>
void forward_pass(MatmulPrecision mm, AmorpheusPass<T>& ws, const AmorpheusLayout& L, const T* P,
                  const NetInputs<T>& in, T* out) {
  const bool critic = L.kind == Kind::Critic;
  const int B = in.batch, Nb = static_cast<int>(in.limbs.parent.size()),
            Na = static_cast<int>(in.limbs.motor_body.size());
  const int Ns = morph::kObsPerBody * Nb;
  const int d = L.cfg.d_model, w = L.in, R = B * Nb;
  ws.Nb = Nb, ws.Na = Na, ws.Ns = Ns;
  ws.motor_body.assign(in.limbs.motor_body.begin(), in.limbs.motor_body.end());

  // x [R, in]: body b's 19 values (critic: and its action; 0 for a body without a motor)
  ws.x.assign(static_cast<std::size_t>(R) * w, T(0));
  for (int i = 0; i < B; ++i)
    for (int b = 0; b < Nb; ++b)
      std::memcpy(ws.x.data() + (static_cast<std::size_t>(i) * Nb + b) * w,
                  in.state + static_cast<std::size_t>(i) * Ns + morph::kObsPerBody * b,
                  sizeof(T) * morph::kObsPerBody);
  if (critic)
    for (int i = 0; i < B; ++i)
      for (int j = 0; j < Na; ++j)
        ws.x[(static_cast<std::size_t>(i) * Nb + ws.motor_body[j]) * w + morph::kObsPerBody] =
            in.action[static_cast<std::size_t>(i) * Na + j];

  // e [R, d] = sqrt(d) * encoder(x);  enc.out [R, d] = transformer_encoder(e)
  ws.e.resize(static_cast<std::size_t>(R) * d);
  linear_forward(mm, ws.e.data(), ws.x.data(), P, L.encoder, R);
  const T scale = std::sqrt(static_cast<T>(d));
  for (T& v : ws.e) v *= scale;
  encoder_forward(mm, ws.enc, ws.e.data(), P, L.layers, L.norm, B, Nb);

  // y [R] = decoder([h ; x]) (actor: tanh); out [B, N_A] gathers the motor bodies
  const int wh = d + w;
  ws.hin.resize(static_cast<std::size_t>(R) * wh);
  for (int r = 0; r < R; ++r) {
    std::memcpy(ws.hin.data() + static_cast<std::size_t>(r) * wh,
                ws.enc.out.data() + static_cast<std::size_t>(r) * d, sizeof(T) * d);
    std::memcpy(ws.hin.data() + static_cast<std::size_t>(r) * wh + d,
                ws.x.data() + static_cast<std::size_t>(r) * w, sizeof(T) * w);
  }
  ws.y.resize(R);
  linear_forward(mm, ws.y.data(), ws.hin.data(), P, L.decoder, R);
  if (!critic) tanh_forward(ws.y.data(), ws.y.data(), R);
  for (int i = 0; i < B; ++i)
    for (int j = 0; j < Na; ++j)
      out[static_cast<std::size_t>(i) * Na + j] =
          ws.y[static_cast<std::size_t>(i) * Nb + ws.motor_body[j]];
  ws.B = B;
}

template <class T>
void backward_pass(MatmulPrecision mm, AmorpheusPass<T>& ws, const AmorpheusLayout& L, const T* P,
                   T* dP, const T* dout, const BackwardRequest<T>& req) {
  const bool critic = L.kind == Kind::Critic;
  const int B = ws.B, Nb = ws.Nb, Na = ws.Na, Ns = ws.Ns, d = L.cfg.d_model, w = L.in;
  const int R = B * Nb, wh = d + w;

  // dy [R]: the gathered bodies get dout, the others (torso) nothing
  detail::zero_resize(ws.dy, R);
  for (int i = 0; i < B; ++i)
    for (int j = 0; j < Na; ++j)
      ws.dy[static_cast<std::size_t>(i) * Nb + ws.motor_body[j]] =
          dout[static_cast<std::size_t>(i) * Na + j];
  // dz [R] = dy (critic) or dy * (1 - y^2) (actor)
  if (critic) {
    ws.dz = ws.dy;
  } else {
    detail::zero_resize(ws.dz, R);
    tanh_backward(ws.dz.data(), ws.dy.data(), ws.y.data(), R);
  }
  // dhin [R, d + in]; split into dh [R, d] and dx [R, in]
  detail::zero_resize(ws.dhin, static_cast<std::size_t>(R) * wh);
  linear_backward(mm, ws.dhin.data(), dP, ws.dz.data(), ws.hin.data(), P, L.decoder, R);
  ws.dh.resize(static_cast<std::size_t>(R) * d);
  ws.dx.resize(static_cast<std::size_t>(R) * w);
  for (int r = 0; r < R; ++r) {
    std::memcpy(ws.dh.data() + static_cast<std::size_t>(r) * d,
                ws.dhin.data() + static_cast<std::size_t>(r) * wh, sizeof(T) * d);
    std::memcpy(ws.dx.data() + static_cast<std::size_t>(r) * w,
                ws.dhin.data() + static_cast<std::size_t>(r) * wh + d, sizeof(T) * w);
  }
  // de [R, d] through the stack, then the sqrt(d) scale and the input projection into dx
  detail::zero_resize(ws.de, static_cast<std::size_t>(R) * d);
  encoder_backward(mm, ws.de.data(), dP, ws.dh.data(), ws.enc, ws.e.data(), P, L.layers, L.norm,
                   ws.scratch);
  const T scale = std::sqrt(static_cast<T>(d));
  for (T& v : ws.de) v *= scale;
  linear_backward(mm, ws.dx.data(), dP, ws.de.data(), ws.x.data(), P, L.encoder, R);
  // scatter dx back onto the state and action layouts
  if (req.d_state)
    for (int i = 0; i < B; ++i)
      for (int b = 0; b < Nb; ++b) {
        T* ds = req.d_state + static_cast<std::size_t>(i) * Ns + morph::kObsPerBody * b;
        const T* dxr = ws.dx.data() + (static_cast<std::size_t>(i) * Nb + b) * w;
        for (int k = 0; k < morph::kObsPerBody; ++k) ds[k] += dxr[k];
      }
  if (req.d_action)
    for (int i = 0; i < B; ++i)
      for (int j = 0; j < Na; ++j)
        req.d_action[static_cast<std::size_t>(i) * Na + j] +=
            ws.dx[(static_cast<std::size_t>(i) * Nb + ws.motor_body[j]) * w + morph::kObsPerBody];
}

}  // namespace

template class Amorpheus<float>;
template class Amorpheus<double>;

}  // namespace anymorph::policy
