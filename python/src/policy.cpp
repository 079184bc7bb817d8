// anymorph.Actor: an exported actor of any family (policy::Network<float>), its batched forward
// pass on numpy, and its weights as a dict of numpy arrays under the PyTorch names.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <mutex>

#include "common.h"
#include "policy/models/families.h"
#include "rl/run_io.h"

namespace anymorph::python {

namespace {

class Actor {
 public:
  Actor(std::unique_ptr<policy::Network<float>> net, std::string source)
      : net_(std::move(net)), ws_(net_->make_workspace()), source_(std::move(source)) {}

  const policy::Network<float>& net() const { return *net_; }
  const std::string& source() const { return source_; }

  // obs (obs_size) or (B, obs_size) -> action (act_size) or (B, act_size), float32. A C-contiguous
  // float32 obs is read in place; `out` (float32, C-contiguous, that shape) is written in place.
  py::array_t<float> act(const py::handle& morph, const py::handle& obs, const py::handle& out) {
    const MorphHandle h = morph_of(morph);
    const rl::MorphSpec& spec = h.spec();
    const int S = spec.obs_dim(), A = spec.act_dim();
    const std::string who = "actor on '" + spec.name + "'";
    auto x = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(obs);
    if (!x) throw py::value_error(who + ": obs is not a numeric array");
    if ((x.ndim() != 1 && x.ndim() != 2) || x.shape(x.ndim() - 1) != S)
      throw py::value_error(who + ": obs has shape " + shape_text(x) + ", expected (" +
                            std::to_string(S) + ",) or (B, " + std::to_string(S) + ")");
    const bool batched = x.ndim() == 2;
    const py::ssize_t B = batched ? x.shape(0) : 1;
    std::vector<py::ssize_t> shape =
        batched ? std::vector<py::ssize_t>{B, A} : std::vector<py::ssize_t>{A};
    py::array_t<float> y;
    if (out.is_none()) {
      y = py::array_t<float>(shape);
    } else {
      const bool f32 = py::isinstance<py::array_t<float>>(out);
      if (f32) y = py::reinterpret_borrow<py::array_t<float>>(out);
      const bool ok = f32 && (y.flags() & py::array::c_style) && y.writeable() &&
                      y.ndim() == py::ssize_t(shape.size()) && y.shape(0) == shape[0] &&
                      (!batched || y.shape(1) == A);
      if (!ok)
        throw py::value_error(who +
                              ": out must be a writable C-contiguous float32 array of "
                              "shape " +
                              (batched ? "(" + std::to_string(B) + ", " : "(") + std::to_string(A) +
                              (batched ? ")" : ",)"));
    }
    if (B == 0) return y;
    const float* state = x.data();
    // A NaN would come back as NaN actions, and the error only at the next env.step.
    const float* bad =
        std::find_if(state, state + B * S, [](float v) { return !std::isfinite(v); });
    if (bad != state + B * S)
      throw py::value_error(who + ": obs holds a non-finite value (" + std::to_string(*bad) +
                            ") at " +
                            (batched ? "row " + std::to_string((bad - state) / S) + ", " : "") +
                            "index " + std::to_string((bad - state) % S));
    float* action = y.mutable_data();
    {
      py::gil_scoped_release nogil;
      std::lock_guard<std::mutex> lock(mu_);
      net_->forward(*ws_, spec.inputs(state, nullptr, int(B)), action);
    }
    return y;
  }

  // name -> read-only (no copy) view of the weights, kept alive by `self`.
  static py::dict state_dict(const py::object& self) {
    const Actor& a = self.cast<const Actor&>();
    const policy::Network<float>& net = *a.net_;
    const std::span<const float> p = net.params();
    py::dict d;
    for (const policy::TensorSpec& s : net.tensors().specs()) {
      std::vector<py::ssize_t> shape(s.shape.begin(), s.shape.end());
      d[py::str(s.name)] = readonly_view(p.data() + s.offset, shape, self);
    }
    return d;
  }

  // Copies every tensor of `d` in after checking names, shapes and finiteness; lists every problem.
  void load_state_dict(const py::dict& d, bool strict) {
    std::string problems;
    std::vector<std::pair<const policy::TensorSpec*, py::array_t<float>>> in;
    for (const policy::TensorSpec& s : net_->tensors().specs()) {
      if (!d.contains(s.name)) {
        problems += "\n  missing '" + s.name + "' " + policy::shape_string(s.shape);
        continue;
      }
      auto a =
          py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(d[s.name.c_str()]);
      std::vector<int64_t> shape;
      if (a)
        for (py::ssize_t i = 0; i < a.ndim(); ++i) shape.push_back(a.shape(i));
      if (!a || shape != s.shape) {
        problems += "\n  '" + s.name + "' has shape " +
                    (a ? policy::shape_string(shape) : std::string("(not an array)")) +
                    ", expected " + policy::shape_string(s.shape);
        continue;
      }
      const float* v = a.data();
      const float* bad = std::find_if(v, v + a.size(), [](float x) { return !std::isfinite(x); });
      if (bad != v + a.size()) {
        problems += "\n  '" + s.name + "' holds a non-finite value at flat index " +
                    std::to_string(bad - v);
        continue;
      }
      in.emplace_back(&s, a);
    }
    if (strict)
      for (const auto& [k, v] : d) {
        const std::string name = py::str(k);
        if (!net_->tensors().find(name)) problems += "\n  unexpected '" + name + "'";
      }
    if (!problems.empty())
      throw py::value_error("load_state_dict into a " + net_->family() + " actor:" + problems);
    std::lock_guard<std::mutex> lock(mu_);
    const std::span<float> p = net_->params();  // non-const: the next forward repacks
    for (const auto& [s, a] : in) std::copy(a.data(), a.data() + a.size(), p.data() + s->offset);
  }

  void save(const std::string& path) const { policy::save_network(path, *net_); }

 private:
  MorphHandle morph_of(const py::handle& morph) {
    if (!py::isinstance<py::str>(morph)) return to_morph(morph);
    const std::string key = morph.cast<std::string>();
    auto it = cache_.find(key);
    if (it == cache_.end()) it = cache_.emplace(key, resolve(key)).first;
    return it->second;
  }

  std::unique_ptr<policy::Network<float>> net_;
  std::unique_ptr<policy::NetWorkspace> ws_;
  std::mutex mu_;  // one forward at a time on the workspace
  std::string source_;
  std::map<std::string, MorphHandle> cache_;  // morphologies given by name or path
};

void require_exists(const std::string& path, const char* what) {
  if (!std::filesystem::exists(path)) {
    PyErr_SetString(PyExc_FileNotFoundError,
                    ("no such " + std::string(what) + ": '" + path + "'").c_str());
    throw py::error_already_set();
  }
}

}  // namespace

const policy::Network<float>* actor_network(const py::handle& obj) {
  return py::isinstance<Actor>(obj) ? &obj.cast<const Actor&>().net() : nullptr;
}

void init_policy(py::module_& m) {
  py::class_<Actor>(m, "Actor",
                    "A trained actor (AnyMorph, Amorpheus or SMP); use anymorph.load_actor")
      .def("act", &Actor::act, py::arg("morph"), py::arg("obs"), py::arg("out") = py::none(),
           "Deterministic action: obs (obs_size,) -> (act_size,), or (B, obs_size) -> "
           "(B, act_size), float32. morph: a name, an MJCF path, a Morphology or an env.")
      .def("state_dict", &Actor::state_dict,
           "The weights as {PyTorch name: read-only float32 array}, views of the actor's own "
           "buffer (no copy; they follow load_state_dict)")
      .def("load_state_dict", &Actor::load_state_dict, py::arg("state_dict"),
           py::arg("strict") = true,
           "Copies {name: array} in (any float dtype, exact shapes); strict: no extra names")
      .def("save", &Actor::save, py::arg("path"), "Writes the weights as safetensors")
      .def_property_readonly("family", [](const Actor& a) { return a.net().family(); })
      .def_property_readonly(
          "observation_layout", [](const Actor& a) { return a.net().observation(); },
          "the observation layout it was trained on: feed it envs made with this observation=")
      .def_property_readonly(
          "metadata", [](const Actor& a) { return a.net().metadata(); },
          "the sizes, as the safetensors __metadata__ holds them")
      .def_property_readonly("source", &Actor::source)
      .def_property_readonly("num_params", [](const Actor& a) { return a.net().params().size(); })
      .def("__repr__", [](const Actor& a) {
        return "<anymorph.Actor " + a.net().family() + ", " +
               std::to_string(a.net().params().size()) + " parameters, from " + a.source() + ">";
      });

  m.def(
      "load_actor",
      [](const std::string& path) {
        require_exists(path, "actor file or run directory");
        const bool dir = std::filesystem::is_directory(path);
        std::unique_ptr<policy::Network<float>> net =
            dir ? rl::load_policy(path) : rl::load_actor_weights(path);
        return std::make_unique<Actor>(std::move(net), path);
      },
      py::arg("path"),
      "An exported actor: an actor.safetensors file, or a run directory holding one");
}

}  // namespace anymorph::python
