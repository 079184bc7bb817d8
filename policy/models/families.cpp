#include "policy/models/families.h"

#include <filesystem>
#include <sstream>
#include <stdexcept>

#include "policy/io/safetensors.h"
#include "policy/nn/features.h"

namespace anymorph::policy {

const std::vector<std::string>& network_families() {
  static const std::vector<std::string> f{"anymorph", "amorpheus", "smp"};
  return f;
}

void check_family(const std::string& family, const std::string& what) {
  for (const auto& f : network_families())
    if (f == family) return;
  std::string k;
  for (const auto& f : network_families()) k += (k.empty() ? "" : ", ") + f;
  throw std::invalid_argument("unknown " + what + " '" + family + "' (available: " + k + ")");
}

// --- AnyMorph adapter ---------------------------------------------------------------------------
namespace {
template <class T>
struct AnyMorphWorkspace final : NetWorkspace {
  Workspace<T> ws;
};
}  // namespace

template <class T>
const std::string& AnyMorphNetwork<T>::family() const {
  static const std::string name = "anymorph";
  return name;
}

template <class T>
std::map<std::string, std::string> AnyMorphNetwork<T>::metadata() const {
  std::map<std::string, std::string> md{{"model", "anymorph"}, {"kind", kind_name(m_.kind())}};
  write_config_metadata(m_.config(), md);
  return md;
}

template <class T>
void AnyMorphNetwork<T>::copy_params_from(const Network<T>& other) {
  const auto* o = dynamic_cast<const AnyMorphNetwork<T>*>(&other);
  if (!o) throw std::invalid_argument("copy_params_from: networks differ in family");
  m_.copy_params_from(o->m_);
}

template <class T>
std::unique_ptr<NetWorkspace> AnyMorphNetwork<T>::make_workspace() const {
  return std::make_unique<AnyMorphWorkspace<T>>();
}

template <class T>
void AnyMorphNetwork<T>::forward(NetWorkspace& ws, const NetInputs<T>& in, T* out) const {
  m_.forward(workspace_as<AnyMorphWorkspace<T>>(ws, "anymorph").ws,
             {in.obs_ids, in.act_ids, in.state, in.action, in.batch}, out);
}

template <class T>
void AnyMorphNetwork<T>::backward(NetWorkspace& ws, const T* dout, const BackwardRequest<T>& req) {
  m_.backward(workspace_as<AnyMorphWorkspace<T>>(ws, "anymorph").ws, dout, req);
}

template <class T>
void AnyMorphNetwork<T>::cross_attention_last(const NetWorkspace& ws, T* out) const {
  m_.cross_attention_last(
      workspace_as<AnyMorphWorkspace<T>>(const_cast<NetWorkspace&>(ws), "anymorph").ws, out);
}

template class AnyMorphNetwork<float>;
template class AnyMorphNetwork<double>;

// --- factory -----------------------------------------------------------------------------------
template <class T>
std::unique_ptr<Network<T>> make_network(const NetworkSpec& spec, Kind kind) {
  check_family(spec.family);
  if (spec.family == "amorpheus") return std::make_unique<Amorpheus<T>>(spec.amorpheus, kind);
  if (spec.family == "smp") return std::make_unique<Smp<T>>(spec.smp, kind);
  return std::make_unique<AnyMorphNetwork<T>>(spec.anymorph, kind);
}
template std::unique_ptr<Network<float>> make_network<float>(const NetworkSpec&, Kind);
template std::unique_ptr<Network<double>> make_network<double>(const NetworkSpec&, Kind);

template <class T>
NetworkSpec spec_of_network(const Network<T>& net) {
  NetworkSpec s;
  s.family = net.family();
  if (const auto* a = dynamic_cast<const AnyMorphNetwork<T>*>(&net))
    s.anymorph = a->model().config();
  if (const auto* a = dynamic_cast<const Amorpheus<T>*>(&net)) s.amorpheus = a->config();
  if (const auto* a = dynamic_cast<const Smp<T>*>(&net)) s.smp = a->config();
  return s;
}
template NetworkSpec spec_of_network<float>(const Network<float>&);
template NetworkSpec spec_of_network<double>(const Network<double>&);

// --- files ---------------------------------------------------------------------------------------
void save_network(const std::string& path, const Network<float>& net) {
  SafeTensors st;
  if (const auto* a = dynamic_cast<const AnyMorphNetwork<float>*>(&net)) {
    st = model_safetensors(a->model(), DType::F32);  // the file AnyMorph has always written
  } else {
    st.metadata = net.metadata();
    for (const TensorSpec& s : net.tensors().specs())
      st.add(s.name, DType::F32, s.shape, net.params().data() + s.offset);
  }
  // Files without the key mean the benchmark's layout, so they keep their bytes.
  if (net.observation() != "benchmark") st.metadata["observation"] = net.observation();
  write_safetensors(path, st);
}

namespace {
Kind kind_from_metadata(const std::map<std::string, std::string>& md, const std::string& path) {
  const auto it = md.find("kind");
  if (it == md.end()) throw std::runtime_error(path + ": __metadata__ lacks 'kind'");
  if (it->second == "actor") return Kind::Actor;
  if (it->second == "critic") return Kind::Critic;
  throw std::runtime_error(path + ": __metadata__ 'kind' = '" + it->second +
                           "' (expected actor or critic)");
}
}  // namespace

std::unique_ptr<Network<float>> load_network(const std::string& path, const Kind* expect) {
  const SafeTensors st = read_safetensors(path);
  const auto it = st.metadata.find("model");
  const std::string family = it == st.metadata.end() ? "anymorph" : it->second;
  try {
    check_family(family, "model");
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error(path + ": __metadata__ names an " + e.what());
  }
  std::unique_ptr<Network<float>> net;
  try {
    if (family == "anymorph") {
      const auto [mcfg, kind] = checkpoint_config(st, path);
      auto a = std::make_unique<AnyMorphNetwork<float>>(mcfg, kind);
      load_model(st, path, a->model());
      net = std::move(a);
    } else {
      const Kind kind = kind_from_metadata(st.metadata, path);
      NetworkSpec spec;
      spec.family = family;
      if (family == "amorpheus")
        spec.amorpheus = Amorpheus<float>::config_from_metadata(st.metadata, path);
      else
        spec.smp = Smp<float>::config_from_metadata(st.metadata, path);
      net = make_network<float>(spec, kind);
      load_tensors(st, path, net->tensors(), net->params(),
                   net->family() + " " + kind_name(net->kind()));
    }
  } catch (const std::invalid_argument& e) {  // a config's validate()
    throw std::runtime_error(path + ": " + e.what());
  }
  if (const auto o = st.metadata.find("observation"); o != st.metadata.end()) {
    try {
      net->set_observation(o->second);
    } catch (const std::invalid_argument& e) {
      throw std::runtime_error(path + ": __metadata__ 'observation': " + e.what());
    }
  }
  if (expect && net->kind() != *expect)
    throw std::runtime_error(path + " holds a " + family + " " + kind_name(net->kind()) + ", not " +
                             (*expect == Kind::Actor ? "an actor" : "a critic"));
  return net;
}

// --- the spec as text (checkpoints) -------------------------------------------------------------
std::string spec_to_string(const NetworkSpec& spec) {
  std::map<std::string, std::string> md = make_network<float>(spec, Kind::Actor)->metadata();
  md.erase("kind");
  std::string out;
  for (const auto& [k, v] : md) out += k + " = " + v + "\n";
  return out;
}

NetworkSpec spec_from_string(const std::string& text, const std::string& source) {
  std::map<std::string, std::string> md;
  std::istringstream is(text);
  std::string line;
  while (std::getline(is, line)) {
    const auto eq = line.find(" = ");
    if (eq == std::string::npos) continue;
    md[line.substr(0, eq)] = line.substr(eq + 3);
  }
  NetworkSpec s;
  const auto it = md.find("model");
  if (it == md.end()) throw std::runtime_error(source + ": network record lacks 'model'");
  s.family = it->second;
  check_family(s.family);
  if (s.family == "amorpheus") s.amorpheus = Amorpheus<float>::config_from_metadata(md, source);
  if (s.family == "smp") s.smp = Smp<float>::config_from_metadata(md, source);
  if (s.family == "anymorph") {
    ModelConfig older;  // records written before act_k_max existed used the paper's
    older.act_k_max = kPhiMaxFrequency;
    s.anymorph = read_config_metadata(md, source, older);
  }
  return s;
}

}  // namespace anymorph::policy
