// What the binding's files share: numpy views and conversions, the physics argument, the
// morphology handle the Python objects hold, and the per-file registration functions that
// module.cpp calls.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "morphologies/morphology.h"
#include "policy/models/network.h"
#include "rl/td3.h"
#include "sim/env.h"
#include "sim/physics.h"

namespace anymorph::python {

namespace py = pybind11;

// A parsed morphology, shared (never changed) by the Python objects built from it, with the
// network inputs (tokens, limb view) computed when a policy first needs them and then shared by
// every copy of the handle. The GIL serialises that first computation.
class MorphHandle {
 public:
  MorphHandle(std::shared_ptr<const morph::Morphology> morph)
      : m(std::move(morph)), cache_(std::make_shared<Cache>()) {}
  std::shared_ptr<const morph::Morphology> m;
  const rl::MorphSpec& spec() const;  // throws like sim::compile_model / morph::limb_view

 private:
  struct Cache {
    std::shared_ptr<const rl::MorphSpec> spec;
  };
  std::shared_ptr<Cache> cache_;
};

// A benchmark name, an MJCF path, or an anymorph.Morphology.
MorphHandle to_morph(const py::handle& obj);
MorphHandle resolve(const std::string& name_or_path);

// sim::Env construction options from the `physics=` and `observation=` strings (sim/physics.h,
// sim/observation.h): an unknown name is a ValueError naming the choices, a backend this build
// lacks a RuntimeError naming its package.
struct PhysicsChoice {
  std::string name = "bullet";
  sim::EnvOptions options;
};
PhysicsChoice parse_physics(const std::string& name, const std::string& observation = "benchmark");

// A read-only numpy view of `n` values at `data`, kept alive by `owner`.
template <class T>
py::array_t<T> readonly_view(const T* data, std::vector<py::ssize_t> shape, py::handle owner) {
  py::array_t<T> a(shape, data, owner);
  py::detail::array_proxy(a.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return a;
}

// A new float32 array of `src` (the one conversion from the simulator's doubles).
py::array_t<float> to_float32(const std::vector<double>& src);
// A new read-only int64 array of `v`.
py::array_t<int64_t> to_int64(const std::vector<int>& v);
// `obj` as a C-contiguous float64 array of exactly `n` values in one dimension, or a ValueError
// "<who>: <what> has shape (...), expected (n,)". Converts other dtypes (a copy); a contiguous
// float64 array is used in place.
py::array_t<double> as_vector(const py::handle& obj, py::ssize_t n, const std::string& who,
                              const char* what);
std::string shape_text(const py::array& a);

// The network of an anymorph.Actor, or null when `obj` is not one.
const policy::Network<float>* actor_network(const py::handle& obj);

// Registration, one function per file.
void init_morph(py::module_& m);
void init_env(py::module_& m);
void init_vec_env(py::module_& m);
void init_policy(py::module_& m);
void init_train(py::module_& m);

}  // namespace anymorph::python
