// anymorph._core: the compiled half of the Python package (python/anymorph/ is the other half).
// C++ exceptions become Python ones: morph::Error -> anymorph.MorphologyError (a ValueError),
// std::invalid_argument -> ValueError, std::logic_error and std::runtime_error -> RuntimeError.
#include <omp.h>

#include <stdexcept>

#include "common.h"
#include "morphologies/error.h"

namespace anymorph::python {

PhysicsChoice parse_physics(const std::string& name, const std::string& observation) {
  PhysicsChoice p;
  p.options.physics = sim::parse_physics(name);  // std::invalid_argument -> ValueError
  p.options.observation = sim::parse_observation(observation);
  sim::require_physics(p.options.physics);  // not compiled in: std::runtime_error
  p.name = sim::physics_name(p.options.physics);
  return p;
}

py::array_t<float> to_float32(const std::vector<double>& src) {
  py::array_t<float> a(static_cast<py::ssize_t>(src.size()));
  float* d = a.mutable_data();
  for (std::size_t i = 0; i < src.size(); ++i) d[i] = static_cast<float>(src[i]);
  return a;
}

py::array_t<int64_t> to_int64(const std::vector<int>& v) {
  py::array_t<int64_t> a(static_cast<py::ssize_t>(v.size()));
  int64_t* d = a.mutable_data();
  for (std::size_t i = 0; i < v.size(); ++i) d[i] = v[i];
  py::detail::array_proxy(a.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return a;
}

std::string shape_text(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i)
    s += std::to_string(a.shape(i)) + (a.ndim() == 1 ? "," : i + 1 < a.ndim() ? ", " : "");
  return s + ")";
}

py::array_t<double> as_vector(const py::handle& obj, py::ssize_t n, const std::string& who,
                              const char* what) {
  auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(obj);
  if (!a)
    throw py::value_error(who + ": " + what + " is not a numeric array (got " +
                          std::string(py::str(py::type::handle_of(obj).attr("__name__"))) + ")");
  if (a.ndim() != 1 || a.shape(0) != n)
    throw py::value_error(who + ": " + what + " has shape " + shape_text(a) + ", expected (" +
                          std::to_string(n) + ",)");
  return a;
}

}  // namespace anymorph::python

PYBIND11_MODULE(_core, m) {
  namespace py = pybind11;
  using namespace anymorph::python;
  m.doc() = "anymorph's C++ core: environments, morphologies, policies, training (see anymorph)";

  py::register_exception<anymorph::morph::Error>(m, "MorphologyError", PyExc_ValueError);

  m.def("physics_choices", &anymorph::sim::available_physics,
        "the physics= backends this build can run (bullet; mujoco when built with libmujoco-dev)");
  m.def(
      "max_threads", [] { return omp_get_max_threads(); }, "OpenMP threads a policy uses");
  m.def(
      "set_threads", [](int n) { omp_set_num_threads(n); }, py::arg("n"),
      "OpenMP threads the policy forward passes use from now on");
  init_morph(m);
  init_env(m);
  init_vec_env(m);
  init_policy(m);
  init_train(m);
}
