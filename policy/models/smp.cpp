#include "policy/models/smp.h"

#include <cmath>
#include <cstring>
#include <stdexcept>

#include "core/rng.h"
#include "morphologies/tokens.h"
#include "policy/nn/activation.h"
#include "policy/nn/attention.h"  // detail::zero_resize
#include "policy/nn/linear.h"

namespace anymorph::policy {

void SmpConfig::validate() const {
  auto need = [](bool ok, const char* field, int v, const char* what) {
    require_field(ok, "smp", field, v, what);
  };
  need(in == morph::kObsPerBody, "in", in, "must be 19 (observation values per body)");
  need(msg > 0, "msg", msg, "must be positive");
  need(up_hidden > 0, "up_hidden", up_hidden, "must be positive");
  need(hidden1 > 0, "hidden1", hidden1, "must be positive");
  need(hidden2 > 0, "hidden2", hidden2, "must be positive");
  need(max_children > 0, "max_children", max_children, "must be positive");
}

SmpLayout::SmpLayout(const SmpConfig& c, Kind k) : cfg(c), kind(k) {
  cfg.validate();
  in = cfg.in + (kind == Kind::Critic ? 1 : 0);
  const int up = cfg.up_hidden, msg = cfg.msg, C = cfg.max_children;
  fc1 = add_linear(tensors, "up.fc1", in, up);
  fc2 = add_linear(tensors, "up.fc2", up + msg * C, up);
  fc3 = add_linear(tensors, "up.fc3", up, msg);
  a1 = add_linear(tensors, "down.action_base.l1", 2 * msg, cfg.hidden1);
  a2 = add_linear(tensors, "down.action_base.l2", cfg.hidden1, cfg.hidden2);
  a3 = add_linear(tensors, "down.action_base.l3", cfg.hidden2, 1);
  m1 = add_linear(tensors, "down.msg_base.l1", 2 * msg, cfg.hidden1);
  m2 = add_linear(tensors, "down.msg_base.l2", cfg.hidden1, cfg.hidden2);
  m3 = add_linear(tensors, "down.msg_base.l3", cfg.hidden2, msg * C);
}

namespace {

constexpr double kNormEps = 1e-12;  // F.normalize's eps

// y [R, C] = x / max(||x_r||, eps) per row; n [R] keeps max(||x_r||, eps). y may alias x.
template <class T>
void l2norm_forward(T* y, T* n, const T* x, int R, int C) {
  for (int r = 0; r < R; ++r) {
    const T* xr = x + static_cast<std::size_t>(r) * C;
    T* yr = y + static_cast<std::size_t>(r) * C;
    T s = 0;
    for (int c = 0; c < C; ++c) s += xr[c] * xr[c];
    const T nr = std::max(std::sqrt(s), static_cast<T>(kNormEps));
    for (int c = 0; c < C; ++c) yr[c] = xr[c] / nr;
    n[r] = nr;
  }
}
// dx [R, C] += (dy - y (y . dy)) / n when the norm was above eps, dy / eps otherwise.
template <class T>
void l2norm_backward(T* dx, const T* dy, const T* y, const T* n, int R, int C) {
  for (int r = 0; r < R; ++r) {
    const T* yr = y + static_cast<std::size_t>(r) * C;
    const T* dyr = dy + static_cast<std::size_t>(r) * C;
    T* dxr = dx + static_cast<std::size_t>(r) * C;
    const bool clipped = n[r] <= static_cast<T>(kNormEps);
    T dot = 0;
    if (!clipped)
      for (int c = 0; c < C; ++c) dot += yr[c] * dyr[c];
    for (int c = 0; c < C; ++c) dxr[c] += (dyr[c] - yr[c] * dot) / n[r];
  }
}

// One forward over a slice of the batch. Rows are body-major: row b * B + i is body b of
// sample i, so one body's rows are one block.
template <class T>
struct SmpPass {
  int B = 0, Nb = 0, Na = 0, Ns = 0;
  std::vector<int> motor_body;  // [N_A]
  std::vector<int> parent;      // [N_B]
  std::vector<int> slot;        // [N_B] index among the parent's children (-1 for the root)
  std::vector<int> child;       // [N_B, C] child in each slot, -1 where absent
  std::vector<char> has_child;  // [N_B]
  Buffer<T> x;                  // [R, in] per-body inputs
  Buffer<T> n1, nrm1;           // [R, up] normalize(fc1(x)); [R] its norms
  Buffer<T> t1;                 // [R, up + msg C] tanh of the concatenation
  Buffer<T> h2;                 // [R, up] tanh(fc2(t1))
  Buffer<T> upm, nrm3;          // [R, msg] up-messages normalize(fc3(h2)); [R]
  Buffer<T> t2;                 // [R, 2 msg] tanh([up ; parent's slot])
  Buffer<T> a1, a2, y;          // [R, h1], [R, h2] relu'd; [R] action head (actor: tanh)
  Buffer<T> mm1, mm2;           // [R, h1], [R, h2] message head, rows of bodies with children
  Buffer<T> down, nrmd;         // [R, msg C] down-messages; [R]
  // backward scratch
  Buffer<T> dy, dz, da1, da2, dt2, dmm1, dmm2, dm3, ddown, dup, dh3, dh2, dc, dn1, dh1, dx;
};

// The batch cut into one slice per thread (slices.h), as the AnyMorph model does.
template <class T>
struct SmpWorkspace final : NetWorkspace {
  int B = 0;
  BatchSlices<T> slices;
  std::vector<SmpPass<T>> parts;  // [slices]
};

template <class T>
void forward_pass(MatmulPrecision mm, SmpPass<T>& ws, const SmpLayout& L, const T* P,
                  const NetInputs<T>& in, T* out);
template <class T>
void backward_pass(MatmulPrecision mm, SmpPass<T>& ws, const SmpLayout& L, const T* P, T* dP,
                   const T* dout, const BackwardRequest<T>& req);

// out [R, L3.out] = L3(relu(L2(relu(L1(x))))); h1 [R, L1.out], h2 [R, L2.out] keep the hiddens.
template <class T>
void mlp_forward(MatmulPrecision mm, T* out, T* h1, T* h2, const T* x, const T* P,
                 const LinearLayout& L1, const LinearLayout& L2, const LinearLayout& L3, int R) {
  linear_forward(mm, h1, x, P, L1, R);
  relu_forward(h1, static_cast<std::size_t>(R) * L1.out);
  linear_forward(mm, h2, h1, P, L2, R);
  relu_forward(h2, static_cast<std::size_t>(R) * L2.out);
  linear_forward(mm, out, h2, P, L3, R);
}
// dx [R, L1.in] += d/dx given dout [R, L3.out]; dh1, dh2 are scratch of the hiddens' sizes.
template <class T>
void mlp_backward(MatmulPrecision mm, T* dx, T* dP, const T* dout, const T* h1, const T* h2,
                  const T* x, const T* P, const LinearLayout& L1, const LinearLayout& L2,
                  const LinearLayout& L3, int R, Buffer<T>& dh1, Buffer<T>& dh2) {
  detail::zero_resize(dh2, static_cast<std::size_t>(R) * L2.out);
  linear_backward(mm, dh2.data(), dP, dout, h2, P, L3, R);
  relu_backward(dh2.data(), h2, dh2.size());
  detail::zero_resize(dh1, static_cast<std::size_t>(R) * L1.out);
  linear_backward(mm, dh1.data(), dP, dh2.data(), h1, P, L2, R);
  relu_backward(dh1.data(), h1, dh1.size());
  linear_backward(mm, dx, dP, dh1.data(), x, P, L1, R);
}

}  // namespace

template <class T>
const std::string& Smp<T>::family() const {
  static const std::string name = "smp";
  return name;
}

template <class T>
std::map<std::string, std::string> Smp<T>::metadata() const {
  std::map<std::string, std::string> md{{"model", "smp"}, {"kind", kind_name(layout_.kind)}};
  write_config_metadata(layout_.cfg, md);
  return md;
}

template <class T>
SmpConfig Smp<T>::config_from_metadata(const std::map<std::string, std::string>& md,
                                       const std::string& path) {
  return read_config_metadata(md, path, SmpConfig{});
}

template <class T>
void Smp<T>::init(uint64_t seed) {
  core::Rng rng(seed);
  T* P = params_.data();
  const SmpLayout& L = layout_;
  for (const LinearLayout* l : {&L.fc1, &L.fc2, &L.fc3, &L.a1, &L.a2, &L.a3, &L.m1, &L.m2, &L.m3}) {
    const double bound = 1.0 / std::sqrt(static_cast<double>(l->in));
    for (std::size_t i = 0; i < static_cast<std::size_t>(l->out) * l->in; ++i)
      P[l->w + i] = static_cast<T>(rng.uniform(-bound, bound));
    for (int i = 0; i < l->out; ++i) P[l->b + i] = static_cast<T>(rng.uniform(-bound, bound));
  }
}

template <class T>
std::unique_ptr<NetWorkspace> Smp<T>::make_workspace() const {
  return std::make_unique<SmpWorkspace<T>>();
}

template <class T>
void Smp<T>::forward(NetWorkspace& wsb, const NetInputs<T>& in, T* out) const {
  SmpWorkspace<T>& ws = workspace_as<SmpWorkspace<T>>(wsb, "smp");
  const SmpLayout& L = layout_;
  const int B = in.batch, Nb = static_cast<int>(in.limbs.parent.size()),
            Na = static_cast<int>(in.limbs.motor_body.size());
  ws.B = 0;  // a forward that throws leaves nothing for backward to misuse
  // Validate here, outside the parallel region (exceptions must not cross it).
  if (B <= 0) throw std::invalid_argument("smp forward: batch must be positive");
  if (!in.state) throw std::invalid_argument("smp forward: state is missing");
  if (L.kind == Kind::Critic && !in.action)
    throw std::invalid_argument("smp forward: the critic needs the action");
  const int Ns = morph::kObsPerBody * Nb;
  check_limbs(in.limbs, Ns, Na, "smp");
  {
    std::vector<int> count(Nb, 0);
    for (int b = 1; b < Nb; ++b)
      if (++count[in.limbs.parent[b]] > L.cfg.max_children)
        throw std::invalid_argument("smp: body " + std::to_string(in.limbs.parent[b]) +
                                    " has more than " + std::to_string(L.cfg.max_children) +
                                    " children, the max_children this model was built with");
  }
  const T* P = params_.data();
  const MatmulPrecision mm = this->matmul_precision();
  run_limb_slices(ws, in, out, [&](auto& part, const NetInputs<T>& slice, T* slice_out) {
    forward_pass(mm, part, L, P, slice, slice_out);
  });
}

template <class T>
void Smp<T>::backward(NetWorkspace& wsb, const T* dout, const BackwardRequest<T>& req) {
  SmpWorkspace<T>& ws = workspace_as<SmpWorkspace<T>>(wsb, "smp");
  const T* P = params_.data();
  const MatmulPrecision mm = this->matmul_precision();
  run_limb_slices_backward(
      ws, "smp", this->kind(), std::span<T>(grads_.data(), grads_.size()), dout, req,
      [&](auto& part, T* dP, const T* slice_dout, const BackwardRequest<T>& slice_req) {
        backward_pass(mm, part, layout_, P, dP, slice_dout, slice_req);
      });
}

namespace {

template <class T>
void forward_pass(MatmulPrecision mm, SmpPass<T>& ws, const SmpLayout& L, const T* P,
                  const NetInputs<T>& in, T* out) {
  const bool critic = L.kind == Kind::Critic;
  const int B = in.batch, Nb = static_cast<int>(in.limbs.parent.size()),
            Na = static_cast<int>(in.limbs.motor_body.size());
  const int Ns = morph::kObsPerBody * Nb;
  const int C = L.cfg.max_children, msg = L.cfg.msg, up = L.cfg.up_hidden;
  const int h1 = L.cfg.hidden1, h2 = L.cfg.hidden2, w = L.in, R = Nb * B;
  const int wc = up + msg * C;  // fc2's input width

  // The tree: each body's slot in its parent, each parent's children by slot.
  ws.parent.assign(in.limbs.parent.begin(), in.limbs.parent.end());
  ws.motor_body.assign(in.limbs.motor_body.begin(), in.limbs.motor_body.end());
  ws.slot.assign(Nb, -1);
  ws.child.assign(static_cast<std::size_t>(Nb) * C, -1);
  ws.has_child.assign(Nb, 0);
  std::vector<int> count(Nb, 0);
  for (int b = 1; b < Nb; ++b) {  // Smp::forward checked that no body has more than C
    const int p = ws.parent[b];
    ws.slot[b] = count[p];
    ws.child[static_cast<std::size_t>(p) * C + count[p]++] = b;
    ws.has_child[p] = 1;
  }
  ws.Nb = Nb, ws.Na = Na, ws.Ns = Ns;
  auto rows = [B](Buffer<T>& buf, int b, int width) {  // body b's block [B, width]
    return buf.data() + static_cast<std::size_t>(b) * B * width;
  };

  // x [R, in]: body b's 19 values (critic: and its action; 0 for a body without a motor)
  ws.x.assign(static_cast<std::size_t>(R) * w, T(0));
  for (int b = 0; b < Nb; ++b)
    for (int i = 0; i < B; ++i)
      std::memcpy(rows(ws.x, b, w) + static_cast<std::size_t>(i) * w,
                  in.state + static_cast<std::size_t>(i) * Ns + morph::kObsPerBody * b,
                  sizeof(T) * morph::kObsPerBody);
  if (critic)
    for (int j = 0; j < Na; ++j)
      for (int i = 0; i < B; ++i)
        rows(ws.x, ws.motor_body[j], w)[static_cast<std::size_t>(i) * w + morph::kObsPerBody] =
            in.action[static_cast<std::size_t>(i) * Na + j];

  // --- bottom-up ---
  // n1 [R, up] = normalize(fc1(x)): independent of the tree, all bodies in one GEMM
  ws.n1.resize(static_cast<std::size_t>(R) * up);
  ws.nrm1.resize(R);
  linear_forward(mm, ws.n1.data(), ws.x.data(), P, L.fc1, R);
  l2norm_forward(ws.n1.data(), ws.nrm1.data(), ws.n1.data(), R, up);
  ws.t1.assign(static_cast<std::size_t>(R) * wc, T(0));
  ws.h2.resize(static_cast<std::size_t>(R) * up);
  ws.upm.resize(static_cast<std::size_t>(R) * msg);
  ws.nrm3.resize(R);
  for (int b = Nb - 1; b >= 0; --b) {  // reverse pre-order: children before their parent
    T* t1 = rows(ws.t1, b, wc);
    for (int i = 0; i < B; ++i) {
      T* row = t1 + static_cast<std::size_t>(i) * wc;
      std::memcpy(row, rows(ws.n1, b, up) + static_cast<std::size_t>(i) * up, sizeof(T) * up);
      for (int k = 0; k < C; ++k) {
        const int c = ws.child[static_cast<std::size_t>(b) * C + k];
        if (c >= 0)
          std::memcpy(row + up + k * msg, rows(ws.upm, c, msg) + static_cast<std::size_t>(i) * msg,
                      sizeof(T) * msg);
      }
    }
    tanh_forward(t1, t1, static_cast<std::size_t>(B) * wc);
    T* hb = rows(ws.h2, b, up);
    linear_forward(mm, hb, t1, P, L.fc2, B);
    tanh_forward(hb, hb, static_cast<std::size_t>(B) * up);
    T* ub = rows(ws.upm, b, msg);
    linear_forward(mm, ub, hb, P, L.fc3, B);
    l2norm_forward(ub, ws.nrm3.data() + static_cast<std::size_t>(b) * B, ub, B, msg);
  }

  // --- top-down ---
  ws.t2.assign(static_cast<std::size_t>(R) * 2 * msg, T(0));
  ws.mm1.assign(static_cast<std::size_t>(R) * h1, T(0));
  ws.mm2.assign(static_cast<std::size_t>(R) * h2, T(0));
  ws.down.assign(static_cast<std::size_t>(R) * msg * C, T(0));
  ws.nrmd.assign(R, T(1));
  for (int b = 0; b < Nb; ++b) {  // pre-order: parents before their children
    T* t2 = rows(ws.t2, b, 2 * msg);
    const int p = ws.parent[b];
    for (int i = 0; i < B; ++i) {
      T* row = t2 + static_cast<std::size_t>(i) * 2 * msg;
      std::memcpy(row, rows(ws.upm, b, msg) + static_cast<std::size_t>(i) * msg, sizeof(T) * msg);
      if (p >= 0)
        std::memcpy(
            row + msg,
            rows(ws.down, p, msg * C) + static_cast<std::size_t>(i) * msg * C + ws.slot[b] * msg,
            sizeof(T) * msg);
    }
    tanh_forward(t2, t2, static_cast<std::size_t>(B) * 2 * msg);
    if (!ws.has_child[b]) continue;  // a leaf's down-messages would reach nobody
    T* db = rows(ws.down, b, msg * C);
    mlp_forward(mm, db, rows(ws.mm1, b, h1), rows(ws.mm2, b, h2), t2, P, L.m1, L.m2, L.m3, B);
    l2norm_forward(db, ws.nrmd.data() + static_cast<std::size_t>(b) * B, db, B, msg * C);
  }
  // action head on every body at once: y [R] (actor: tanh); out [B, N_A] gathers motor bodies
  ws.a1.resize(static_cast<std::size_t>(R) * h1);
  ws.a2.resize(static_cast<std::size_t>(R) * h2);
  ws.y.resize(R);
  mlp_forward(mm, ws.y.data(), ws.a1.data(), ws.a2.data(), ws.t2.data(), P, L.a1, L.a2, L.a3, R);
  if (!critic) tanh_forward(ws.y.data(), ws.y.data(), R);
  for (int j = 0; j < Na; ++j)
    for (int i = 0; i < B; ++i)
      out[static_cast<std::size_t>(i) * Na + j] =
          ws.y[static_cast<std::size_t>(ws.motor_body[j]) * B + i];
  ws.B = B;
}

template <class T>
void backward_pass(MatmulPrecision mm, SmpPass<T>& ws, const SmpLayout& L, const T* P, T* dP,
                   const T* dout, const BackwardRequest<T>& req) {
  const bool critic = L.kind == Kind::Critic;
  const int B = ws.B, Nb = ws.Nb, Na = ws.Na, Ns = ws.Ns;
  const int C = L.cfg.max_children, msg = L.cfg.msg, up = L.cfg.up_hidden, w = L.in, R = Nb * B;
  const int wc = up + msg * C;
  auto rows = [B](Buffer<T>& buf, int b, int width) {
    return buf.data() + static_cast<std::size_t>(b) * B * width;
  };

  // action head: dy [R] from the gathered bodies -> dz -> dt2 [R, 2 msg]
  detail::zero_resize(ws.dy, R);
  for (int j = 0; j < Na; ++j)
    for (int i = 0; i < B; ++i)
      ws.dy[static_cast<std::size_t>(ws.motor_body[j]) * B + i] =
          dout[static_cast<std::size_t>(i) * Na + j];
  if (critic) {
    ws.dz = ws.dy;
  } else {
    detail::zero_resize(ws.dz, R);
    tanh_backward(ws.dz.data(), ws.dy.data(), ws.y.data(), R);
  }
  detail::zero_resize(ws.dt2, static_cast<std::size_t>(R) * 2 * msg);
  mlp_backward(mm, ws.dt2.data(), dP, ws.dz.data(), ws.a1.data(), ws.a2.data(), ws.t2.data(), P,
               L.a1, L.a2, L.a3, R, ws.da1, ws.da2);

  // --- top-down, in reverse (leaves first): each body's dt2 is complete once its children
  // have added their slots' gradients to its down-messages ---
  detail::zero_resize(ws.ddown, static_cast<std::size_t>(R) * msg * C);
  detail::zero_resize(ws.dup, static_cast<std::size_t>(R) * msg);
  for (int b = Nb - 1; b >= 0; --b) {
    T* dt2 = rows(ws.dt2, b, 2 * msg);
    if (ws.has_child[b]) {
      detail::zero_resize(ws.dm3, static_cast<std::size_t>(B) * msg * C);
      l2norm_backward(ws.dm3.data(), rows(ws.ddown, b, msg * C), rows(ws.down, b, msg * C),
                      ws.nrmd.data() + static_cast<std::size_t>(b) * B, B, msg * C);
      mlp_backward(mm, dt2, dP, ws.dm3.data(), rows(ws.mm1, b, L.cfg.hidden1),
                   rows(ws.mm2, b, L.cfg.hidden2), rows(ws.t2, b, 2 * msg), P, L.m1, L.m2, L.m3, B,
                   ws.dmm1, ws.dmm2);
    }
    // through t2 = tanh([up ; parent slot]): in place, dt2 becomes d(pre-tanh)
    const T* t2 = rows(ws.t2, b, 2 * msg);
    for (std::size_t k = 0; k < static_cast<std::size_t>(B) * 2 * msg; ++k)
      dt2[k] *= T(1) - t2[k] * t2[k];
    const int p = ws.parent[b];
    for (int i = 0; i < B; ++i) {
      const T* g = dt2 + static_cast<std::size_t>(i) * 2 * msg;
      T* du = rows(ws.dup, b, msg) + static_cast<std::size_t>(i) * msg;
      for (int k = 0; k < msg; ++k) du[k] += g[k];
      if (p >= 0) {
        T* dd =
            rows(ws.ddown, p, msg * C) + static_cast<std::size_t>(i) * msg * C + ws.slot[b] * msg;
        for (int k = 0; k < msg; ++k) dd[k] += g[msg + k];
      }
    }
  }

  // --- bottom-up, in reverse (root first): a body's up-message gradient is complete once its
  // parent has passed back its slot ---
  detail::zero_resize(ws.dn1, static_cast<std::size_t>(R) * up);
  for (int b = 0; b < Nb; ++b) {
    detail::zero_resize(ws.dh3, static_cast<std::size_t>(B) * msg);
    l2norm_backward(ws.dh3.data(), rows(ws.dup, b, msg), rows(ws.upm, b, msg),
                    ws.nrm3.data() + static_cast<std::size_t>(b) * B, B, msg);
    T* hb = rows(ws.h2, b, up);
    detail::zero_resize(ws.dh2, static_cast<std::size_t>(B) * up);
    linear_backward(mm, ws.dh2.data(), dP, ws.dh3.data(), hb, P, L.fc3, B);
    for (std::size_t k = 0; k < ws.dh2.size(); ++k) ws.dh2[k] *= T(1) - hb[k] * hb[k];
    detail::zero_resize(ws.dc, static_cast<std::size_t>(B) * wc);
    const T* t1 = rows(ws.t1, b, wc);
    linear_backward(mm, ws.dc.data(), dP, ws.dh2.data(), t1, P, L.fc2, B);
    for (std::size_t k = 0; k < ws.dc.size(); ++k) ws.dc[k] *= T(1) - t1[k] * t1[k];
    for (int i = 0; i < B; ++i) {
      const T* g = ws.dc.data() + static_cast<std::size_t>(i) * wc;
      T* dn = rows(ws.dn1, b, up) + static_cast<std::size_t>(i) * up;
      for (int k = 0; k < up; ++k) dn[k] += g[k];
      for (int s = 0; s < C; ++s) {
        const int c = ws.child[static_cast<std::size_t>(b) * C + s];
        if (c < 0) continue;
        T* du = rows(ws.dup, c, msg) + static_cast<std::size_t>(i) * msg;
        for (int k = 0; k < msg; ++k) du[k] += g[up + s * msg + k];
      }
    }
  }
  // fc1 on every body at once, then dx back onto the state and action layouts
  detail::zero_resize(ws.dh1, static_cast<std::size_t>(R) * up);
  l2norm_backward(ws.dh1.data(), ws.dn1.data(), ws.n1.data(), ws.nrm1.data(), R, up);
  const bool need_dx = req.d_state || req.d_action;
  if (need_dx) detail::zero_resize(ws.dx, static_cast<std::size_t>(R) * w);
  linear_backward(mm, need_dx ? ws.dx.data() : nullptr, dP, ws.dh1.data(), ws.x.data(), P, L.fc1,
                  R);
  if (req.d_state)
    for (int b = 0; b < Nb; ++b)
      for (int i = 0; i < B; ++i) {
        T* ds = req.d_state + static_cast<std::size_t>(i) * Ns + morph::kObsPerBody * b;
        const T* g = rows(ws.dx, b, w) + static_cast<std::size_t>(i) * w;
        for (int k = 0; k < morph::kObsPerBody; ++k) ds[k] += g[k];
      }
  if (req.d_action)
    for (int j = 0; j < Na; ++j)
      for (int i = 0; i < B; ++i)
        req.d_action[static_cast<std::size_t>(i) * Na + j] +=
            rows(ws.dx, ws.motor_body[j], w)[static_cast<std::size_t>(i) * w + morph::kObsPerBody];
}

}  // namespace

template class Smp<float>;
template class Smp<double>;

}  // namespace anymorph::policy
