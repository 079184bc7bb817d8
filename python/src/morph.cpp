// anymorph.Morphology (read-only), the benchmark's names and tasks, variants and random bodies.
#include <filesystem>
#include <optional>
#include <tuple>

#include "common.h"
#include "morphologies/geometry.h"
#include "morphologies/library.h"
#include "morphologies/mjcf.h"
#include "morphologies/tasks.h"
#include "morphologies/tokens.h"
#include "sim/model.h"

namespace anymorph::python {

namespace mo = anymorph::morph;

const rl::MorphSpec& MorphHandle::spec() const {
  if (!cache_->spec) {
    // Tokens as sim::Env orders them (actions in the simulator's motor order), the limb view as
    // rl::spec_of checks it, without building a Bullet world.
    const sim::Model md = sim::compile_model(*m);
    auto s = std::make_shared<rl::MorphSpec>();
    s->name = md.name;
    for (int t : mo::observation_tokens(*m)) s->obs_ids.push_back(t);
    const std::vector<int> act = mo::action_tokens(*m);
    for (int src : md.motor_source) s->act_ids.push_back(act.at(src));
    const mo::LimbView v = mo::limb_view(*m);
    s->parent = v.parent;
    s->motor_body = v.motor_body;
    bool same = md.nbody == int(s->parent.size()) && md.nu == int(s->motor_body.size());
    for (int j = 0; same && j < md.nu; ++j)
      same = md.motor_dof[j] == sim::link_dof(s->motor_body[j]);
    if (!same)
      throw std::logic_error("morphology '" + md.name +
                             "': its limb view does not match its simulation model");
    cache_->spec = std::move(s);
  }
  return *cache_->spec;
}

MorphHandle resolve(const std::string& name_or_path) {
  const bool path = name_or_path.find('/') != std::string::npos ||
                    (name_or_path.size() > 4 && name_or_path.ends_with(".xml"));
  if (path && !std::filesystem::exists(name_or_path)) {
    PyErr_SetString(PyExc_FileNotFoundError, ("no such MJCF file: '" + name_or_path + "'").c_str());
    throw py::error_already_set();
  }
  return {std::make_shared<const mo::Morphology>(mo::resolve_morphology(name_or_path))};
}

MorphHandle to_morph(const py::handle& obj) {
  if (py::isinstance<MorphHandle>(obj)) return obj.cast<MorphHandle>();
  if (py::isinstance<py::str>(obj)) return resolve(obj.cast<std::string>());
  if (py::hasattr(obj, "__fspath__")) return resolve(py::str(obj.attr("__fspath__")()));
  if (py::hasattr(obj, "morphology")) return to_morph(obj.attr("morphology"));
  throw py::type_error("expected a morphology name, an MJCF path or an anymorph.Morphology, got " +
                       std::string(py::str(py::type::handle_of(obj).attr("__name__"))));
}

namespace {

py::tuple vec3(const mo::Vec3& v) {
  return py::make_tuple(v[0], v[1], v[2]);
}

py::list joints_of(const mo::Morphology& m) {
  py::list out;
  for (std::size_t b = 0; b < m.bodies.size(); ++b)
    for (const mo::Joint& j : m.bodies[b].joints) {
      py::dict d;
      d["name"] = j.name;
      d["body"] = int(b);
      d["type"] = j.type == mo::JointType::Hinge ? "hinge" : "slide";
      d["pos"] = vec3(j.pos);
      d["axis"] = vec3(j.axis);
      d["limited"] = j.limited;
      d["range"] = py::make_tuple(j.range_lo, j.range_hi);
      d["stiffness"] = j.stiffness;
      d["damping"] = j.damping;
      d["armature"] = j.armature;
      d["ref"] = j.ref;
      out.append(d);
    }
  return out;
}

// Motors in action order (the simulator's), each with the body whose hinge it drives.
py::list motors_of(const MorphHandle& h) {
  const mo::Morphology& m = *h.m;
  const sim::Model md = sim::compile_model(m);
  py::list out;
  for (int u = 0; u < md.nu; ++u) {
    const mo::Motor& x = m.motors.at(md.motor_source[u]);
    py::dict d;
    d["name"] = x.name;
    d["joint"] = x.joint;
    d["body"] = sim::dof_link(md.motor_dof[u]);
    d["gear"] = x.gear;
    d["ctrllimited"] = x.ctrllimited;
    d["ctrlrange"] = py::make_tuple(md.ctrl_lo[u], md.ctrl_hi[u]);
    out.append(d);
  }
  return out;
}

}  // namespace

void init_morph(py::module_& m) {
  py::class_<MorphHandle>(m, "Morphology",
                          "A robot as parsed from MJCF or built from a benchmark recipe; "
                          "read-only. Bodies are in pre-order (the observation order), motors "
                          "and action tokens in action order.")
      .def_property_readonly("name", [](const MorphHandle& h) { return h.m->name; })
      .def_property_readonly("family", [](const MorphHandle& h) { return h.m->family; })
      .def_property_readonly(
          "source", [](const MorphHandle& h) { return h.m->source; },
          "the file it came from, or the recipe that made it")
      .def_property_readonly(
          "base",
          [](const MorphHandle& h) -> py::object {
            if (h.m->base.empty()) return py::none();
            return py::str(h.m->base);
          },
          "the benchmark body this is a length variant of (its episode ends by that body's "
          "limits, scaled), or None")
      .def_property_readonly("obs_size",
                             [](const MorphHandle& h) { return mo::observation_size(*h.m); })
      .def_property_readonly("act_size",
                             [](const MorphHandle& h) { return int(h.m->motors.size()); })
      .def_property_readonly("timestep", [](const MorphHandle& h) { return h.m->option.timestep; })
      .def_property_readonly("total_mass",
                             [](const MorphHandle& h) { return mo::total_mass(*h.m); })
      .def_property_readonly("bodies",
                             [](const MorphHandle& h) {
                               py::list l;
                               for (const auto& b : h.m->bodies) l.append(b.name);
                               return py::tuple(l);
                             })
      .def_property_readonly(
          "parents",
          [](const MorphHandle& h) {
            py::list l;
            for (const auto& b : h.m->bodies) l.append(b.parent);
            return py::tuple(l);
          },
          "parent body of each body, -1 for the root")
      .def_property_readonly(
          "masses",
          [](const MorphHandle& h) {
            py::array_t<double> a(py::ssize_t(h.m->bodies.size()));
            for (std::size_t i = 0; i < h.m->bodies.size(); ++i)
              a.mutable_data()[i] = h.m->bodies[i].mass;
            py::detail::array_proxy(a.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
            return a;
          },
          "kg, per body")
      .def_property_readonly(
          "joints", [](const MorphHandle& h) { return py::tuple(joints_of(*h.m)); },
          "every joint (root: slide x, slide z, hinge y), with its body index")
      .def_property_readonly(
          "motors", [](const MorphHandle& h) { return py::tuple(motors_of(h)); },
          "motors in action order, with the body each one drives")
      .def_property_readonly(
          "obs_tokens", [](const MorphHandle& h) { return to_int64(mo::observation_tokens(*h.m)); },
          "one token per observation value (19 per body)")
      .def_property_readonly(
          "act_tokens",
          [](const MorphHandle& h) {
            const auto& ids = h.spec().act_ids;
            return to_int64(std::vector<int>(ids.begin(), ids.end()));
          },
          "one token per action value, in action order")
      .def_property_readonly(
          "motor_bodies", [](const MorphHandle& h) { return to_int64(h.spec().motor_body); },
          "the body each action value drives")
      .def(
          "to_mjcf", [](const MorphHandle& h) { return mo::write_mjcf(*h.m); },
          "MJCF text (MuJoCo loads it; anymorph.parse_mjcf reads it back)")
      .def("__repr__", [](const MorphHandle& h) {
        return "<anymorph.Morphology " + h.m->name + ": " + h.m->family + ", " +
               std::to_string(h.m->bodies.size()) + " bodies, " +
               std::to_string(h.m->motors.size()) + " motors, obs " +
               std::to_string(mo::observation_size(*h.m)) + ">";
      });

  m.def(
      "morphology", [](const py::handle& obj) { return to_morph(obj); }, py::arg("name_or_path"),
      "A benchmark morphology by name, or an MJCF file by path (anything with '/' or ending in "
      ".xml)");
  m.def(
      "parse_mjcf",
      [](const std::string& xml, const std::string& name, const std::string& base_dir) {
        return MorphHandle{
            std::make_shared<const mo::Morphology>(mo::parse_mjcf(xml, name, base_dir))};
      },
      py::arg("xml"), py::arg("name") = "<string>", py::arg("base_dir") = ".",
      "A morphology from MJCF text; `name` labels errors, `base_dir` resolves includes");
  m.def(
      "morphologies",
      [](const std::optional<std::string>& task, const std::optional<std::string>& split) {
        if (!task) {
          if (split)
            throw std::invalid_argument("morphologies(split='" + *split +
                                        "') needs a task (one of anymorph.tasks())");
          return mo::benchmark_names();
        }
        const mo::Task& t = mo::find_task(*task);
        if (!split) {
          std::vector<std::string> all = t.train;
          all.insert(all.end(), t.test.begin(), t.test.end());
          return all;
        }
        if (*split == "train") return t.train;
        if (*split == "test") return t.test;
        throw std::invalid_argument("split '" + *split + "': expected 'train' or 'test'");
      },
      py::arg("task") = py::none(), py::arg("split") = py::none(),
      "Benchmark morphology names: all 32, a task's, or one split of a task");
  m.def("tasks", &mo::task_names, "the eight benchmark tasks");
  m.def("templates", &mo::template_names, "the four family templates");
  m.def(
      "_generate",
      [](const py::handle& base,
         const std::vector<std::tuple<std::string, std::string, double>>& ops,
         const std::string& name) {
        const MorphHandle b = to_morph(base);
        std::vector<mo::Operation> o;
        for (const auto& [kind, body, factor] : ops) {
          if (kind == "prune")
            o.push_back({mo::Operation::Kind::Prune, body, 1});
          else if (kind == "splice")
            o.push_back({mo::Operation::Kind::Splice, body, 1});
          else if (kind == "scale")
            o.push_back({mo::Operation::Kind::Scale, body, factor});
          else
            throw std::invalid_argument("operation '" + kind +
                                        "': expected prune, splice or scale");
        }
        if (name.empty() || name.find_first_of("/\\") != std::string::npos)
          throw std::invalid_argument("name '" + name +
                                      "': use a plain name (it becomes the file name)");
        mo::Morphology v = mo::apply_operations(*b.m, o);
        if (v.motors.empty()) throw mo::Error(name + ": the operations leave no motor");
        v.name = name;
        v.source = b.m->name + (o.empty() ? "" : ": " + mo::describe(o));
        mo::record_base(v, *b.m);
        return MorphHandle{std::make_shared<const mo::Morphology>(std::move(v))};
      },
      py::arg("template"), py::arg("ops"), py::arg("name"));
  m.def(
      "_random",
      [](const std::string& family, int count, uint64_t seed) {
        if (count < 1)
          throw std::invalid_argument("count must be at least 1, got " + std::to_string(count));
        std::vector<MorphHandle> out;
        for (auto& v : mo::random_variants(family, count, seed))
          out.push_back({std::make_shared<const mo::Morphology>(std::move(v))});
        return out;
      },
      py::arg("family"), py::arg("count"), py::arg("seed"));
  m.def(
      "_lengths",
      [](const py::handle& base, int count, uint64_t seed, double spread) {
        std::vector<MorphHandle> out;
        for (auto& v : mo::length_variants(*to_morph(base).m, count, seed, spread))
          out.push_back({std::make_shared<const mo::Morphology>(std::move(v))});
        return out;
      },
      py::arg("base"), py::arg("count"), py::arg("seed"), py::arg("spread"));
}

}  // namespace anymorph::python
