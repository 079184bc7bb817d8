#include "tools/policy_check.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace anymorph::policy {

double max_rel_error(std::span<const double> got, std::span<const double> want) {
  if (got.size() != want.size()) return INFINITY;
  double diff = 0, scale = 0;
  for (std::size_t i = 0; i < got.size(); ++i) {
    const double e = std::abs(got[i] - want[i]);
    diff = std::isnan(e) ? INFINITY : std::max(diff, e);
    scale = std::max(scale, std::abs(want[i]));
  }
  if (diff == 0) return 0;
  return scale > 0 ? diff / scale : INFINITY;
}

double ParityReport::worst() const {
  double w = 0;
  for (const auto& e : entries) w = std::max(w, e.rel_error);
  return w;
}

namespace {
const StTensor& need(const SafeTensors& st, const std::string& path, const std::string& name,
                     std::vector<int64_t> shape) {
  const StTensor& t = st.at(name, path);
  if (t.shape != shape)
    throw std::runtime_error(path + ": tensor '" + name + "' has shape " + shape_string(t.shape) +
                             ", expected " + shape_string(shape));
  return t;
}
}  // namespace

template <class T>
ParityReport run_parity(const SafeTensors& weights, const std::string& weights_path,
                        const SafeTensors& io, const std::string& io_path, const SafeTensors* grads,
                        const std::string& grads_path, MatmulPrecision mm) {
  auto [cfg, kind] = checkpoint_config(weights, weights_path);
  if (!weights.metadata.count("kind")) kind = io.find("action") ? Kind::Critic : Kind::Actor;
  Model<T> model(cfg, kind);
  load_model(weights, weights_path, model);
  model.set_matmul_precision(mm);

  const StTensor& ot = io.at("obs_ids", io_path);
  const StTensor& at = io.at("act_ids", io_path);
  if (ot.shape.size() != 1 || at.shape.size() != 1)
    throw std::runtime_error(io_path + ": obs_ids and act_ids must be 1-D");
  const std::vector<int64_t> obs = ot.values<int64_t>(), act = at.values<int64_t>();
  const int Ns = static_cast<int>(obs.size()), Na = static_cast<int>(act.size());
  const StTensor& st = io.at("state", io_path);
  if (st.shape.size() != 2 || st.shape[1] != Ns)
    throw std::runtime_error(io_path + ": state has shape " + shape_string(st.shape) +
                             ", expected [B, " + std::to_string(Ns) + "]");
  const int B = static_cast<int>(st.shape[0]);
  const std::vector<T> state = st.values<T>();
  std::vector<T> action;
  if (kind == Kind::Critic) action = need(io, io_path, "action", {B, Na}).values<T>();

  ParityReport rep;
  rep.kind = kind;
  rep.config = cfg;
  auto compare = [&](const std::string& name, const std::vector<T>& got, const StTensor& want) {
    const std::vector<double> g(got.begin(), got.end()), w = want.values<double>();
    rep.entries.push_back({name, max_rel_error(g, w), w.size()});
  };

  Workspace<T> ws;
  std::vector<T> out(static_cast<std::size_t>(B) * Na);
  model.forward(ws, {obs, act, state.data(), action.empty() ? nullptr : action.data(), B},
                out.data());
  compare("output", out, need(io, io_path, "output", {B, Na}));
  if (io.find("cross_attention_last")) {
    std::vector<T> ca(static_cast<std::size_t>(B) * Na * Ns);
    model.cross_attention_last(ws, ca.data());
    compare("cross_attention_last", ca, need(io, io_path, "cross_attention_last", {B, Na, Ns}));
  }
  if (const StTensor* cot = io.find("cotangent")) {
    if (cot->shape != std::vector<int64_t>{B, Na})
      throw std::runtime_error(io_path + ": cotangent has shape " + shape_string(cot->shape));
    const std::vector<T> dout = cot->values<T>();
    std::vector<T> ds(state.size(), T(0)), da(action.size(), T(0));
    model.zero_grad();
    BackwardRequest<T> req;
    req.d_state = ds.data();
    if (kind == Kind::Critic) req.d_action = da.data();
    model.backward(ws, dout.data(), req);
    if (io.find("grad_state")) compare("grad_state", ds, need(io, io_path, "grad_state", {B, Ns}));
    if (kind == Kind::Critic && io.find("grad_action"))
      compare("grad_action", da, need(io, io_path, "grad_action", {B, Na}));
    if (grads) {
      for (const TensorSpec& s : model.tensors().specs()) {
        const StTensor* g = grads->find(s.name);
        if (!g) throw std::runtime_error(grads_path + ": no gradient for '" + s.name + "'");
        if (g->shape != s.shape)
          throw std::runtime_error(grads_path + ": gradient '" + s.name + "' has shape " +
                                   shape_string(g->shape) + ", expected " + shape_string(s.shape));
        const auto gs = model.grads().subspan(s.offset, s.size);
        compare("grad:" + s.name, std::vector<T>(gs.begin(), gs.end()), *g);
      }
    }
  } else if (grads) {
    throw std::runtime_error(io_path + ": gradients given but the io file has no 'cotangent'");
  }
  return rep;
}

template ParityReport run_parity<float>(const SafeTensors&, const std::string&, const SafeTensors&,
                                        const std::string&, const SafeTensors*, const std::string&,
                                        MatmulPrecision);
template ParityReport run_parity<double>(const SafeTensors&, const std::string&, const SafeTensors&,
                                         const std::string&, const SafeTensors*, const std::string&,
                                         MatmulPrecision);

}  // namespace anymorph::policy
