// anymorph.train / anymorph.evaluate / anymorph.reproduce: the C++ trainer, evaluator and
// reproduction check (what `anymorph train`, `eval` and `reproduce` run), with Td3Config's fields
// as keyword arguments and the results as dicts.
#include <omp.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <type_traits>

#include "common.h"
#include "morphologies/library.h"
#include "rl/evaluate.h"
#include "rl/reproduce.h"
#include "rl/run_io.h"
#include "rl/trainer.h"

namespace anymorph::python {

namespace {

namespace fs = std::filesystem;

// The valid keyword names, for error messages: Td3Config's fields (rl::visit_fields).
std::string field_names() {
  std::string s;
  rl::Td3Config c;
  rl::visit_fields(c, [&](const char* name, auto&, const char*) {
    s += (s.empty() ? "" : ", ") + std::string(name);
  });
  return s;
}

template <class T>
T field_value(const char* name, const py::handle& v) {
  const std::string who = std::string("train(") + name + "=...)";
  const std::string type = py::str(py::type::handle_of(v).attr("__name__"));
  if constexpr (std::is_same_v<T, std::string>) {
    if (!py::isinstance<py::str>(v)) throw py::type_error(who + ": expected a str, got " + type);
    return v.cast<std::string>();
  } else if constexpr (std::is_same_v<T, std::vector<std::string>>) {
    // A list of names or paths, or one comma-separated string as on the command line.
    std::vector<std::string> out;
    if (py::isinstance<py::str>(v)) {
      std::stringstream ss(v.cast<std::string>());
      std::string item;
      while (std::getline(ss, item, ','))
        if (!item.empty()) out.push_back(item);
      return out;
    }
    if (!py::isinstance<py::sequence>(v))
      throw py::type_error(who + ": expected a list of str, got " + type);
    for (const py::handle& x : v.cast<py::sequence>()) {
      if (py::isinstance<py::str>(x))
        out.push_back(x.cast<std::string>());
      else if (py::hasattr(x, "__fspath__"))
        out.push_back(py::str(x.attr("__fspath__")()));
      else
        throw py::type_error(who + ": expected a list of str, found a " +
                             std::string(py::str(py::type::handle_of(x).attr("__name__"))));
    }
    return out;
  } else if constexpr (std::is_same_v<T, bool>) {
    if (!py::isinstance<py::bool_>(v)) throw py::type_error(who + ": expected a bool, got " + type);
    return v.cast<bool>();
  } else if constexpr (std::is_integral_v<T>) {
    if (py::isinstance<py::bool_>(v) || !py::isinstance<py::int_>(v))
      throw py::type_error(who + ": expected an int, got " + type);
    return v.cast<T>();
  } else {
    if (py::isinstance<py::bool_>(v) ||
        !(py::isinstance<py::int_>(v) || py::isinstance<py::float_>(v)))
      throw py::type_error(who + ": expected a number, got " + type);
    return v.cast<T>();
  }
}

// Defaults, or a config file (a run's config.toml), then the keyword arguments over them.
rl::Td3Config make_config(const py::dict& flags, const std::string& config_file) {
  rl::Td3Config cfg;
  if (!config_file.empty()) {
    std::ifstream f(config_file);
    if (!f) throw std::runtime_error("cannot read config file " + config_file);
    std::stringstream ss;
    ss << f.rdbuf();
    cfg = rl::parse_config_toml(ss.str(), config_file);
  }
  for (const auto& [k, v] : flags) {
    const std::string key = py::str(k);
    bool found = false;
    rl::visit_fields(cfg, [&](const char* name, auto& field, const char*) {
      if (key != name) return;
      found = true;
      field = field_value<std::decay_t<decltype(field)>>(name, v);
    });
    if (!found)
      throw py::type_error("train() got an unknown flag '" + key + "'; valid flags: " +
                           field_names() + " (and out, resume, quiet, max_minutes, config)");
  }
  return cfg;
}

py::dict config_dict(const rl::Td3Config& cfg) {
  py::dict d;
  rl::Td3Config c = cfg;
  rl::visit_fields(c, [&](const char* name, auto& field, const char*) { d[name] = field; });
  return d;
}

py::dict log_dict(const std::string& path) {
  py::dict d;
  if (!fs::exists(path)) return d;
  const rl::LogTable t = rl::read_log(path);
  for (std::size_t c = 0; c < t.header.size(); ++c) {
    std::vector<double> col;
    for (const auto& row : t.rows) col.push_back(row[c]);
    d[py::str(t.header[c])] = col;
  }
  return d;
}

py::dict mean_ci(const rl::MeanCI& m) {
  py::dict d;
  d["mean"] = m.mean;
  d["ci95"] = m.half_width;
  d["n"] = m.n;
  return d;
}

py::dict eval_dict(const rl::EvalResult& r) {
  py::dict d, morphs;
  d["split"] = r.split;
  d["policy"] = r.policy;
  d["physics"] = r.physics;
  for (const rl::MorphEval& m : r.morphs) {
    py::dict e = mean_ci(m.ret);
    e["returns"] = m.returns;
    e["lengths"] = m.lengths;
    morphs[py::str(m.name)] = e;
  }
  d["morphs"] = morphs;
  d["overall"] = mean_ci(r.overall);    // over the bodies' means
  d["episodes"] = mean_ci(r.episodes);  // every episode pooled
  return d;
}

// Restores the calling thread's OpenMP thread count (the trainer and evaluator set their own).
struct OmpThreadsGuard {
  int n = omp_get_max_threads();
  ~OmpThreadsGuard() { omp_set_num_threads(n); }
};

py::dict train(const std::string& out, const py::dict& flags, bool resume, bool quiet,
               double max_minutes, const std::string& config_file) {
  rl::Td3Config cfg = make_config(flags, config_file);
  if (out.empty()) throw std::invalid_argument("train() needs out='runs/NAME'");
  if (resume && !config_file.empty())
    throw std::invalid_argument("train(resume=True) reads the run's own config; drop config=");
  if (resume) {
    // The run's saved configuration, with a new step budget if one is given (as the CLI does).
    rl::Td3Config saved = rl::read_run_config(out);
    if (flags.contains("steps")) saved.total_steps = cfg.total_steps;
    if (flags.contains("model") && cfg.model != saved.model)
      throw std::invalid_argument("cannot resume " + out + " as model " + cfg.model + ": it is a " +
                                  saved.model + " run");
    cfg = saved;
  }
  rl::TrainOptions opt;
  opt.out_dir = out;
  opt.resume = resume;
  opt.quiet = quiet;
  opt.max_minutes = max_minutes;
  // Ctrl-C stops the run at its next checkpoint (the run resumes from it).
  opt.on_checkpoint = [](int64_t) {
    py::gil_scoped_acquire gil;
    if (PyErr_CheckSignals() != 0) throw py::error_already_set();
  };
  const std::vector<morph::Morphology> morphs = rl::training_morphologies(cfg);
  rl::TrainSummary s;
  {
    OmpThreadsGuard threads;
    py::gil_scoped_release nogil;
    s = rl::train(cfg, opt);
  }
  py::dict d, last;
  d["out"] = out;
  d["env_steps"] = s.env_steps;
  d["updates"] = s.updates;
  d["rounds"] = s.rounds;
  for (std::size_t k = 0; k < morphs.size() && k < s.last_returns.size(); ++k)
    last[py::str(morphs[k].name)] = s.last_returns[k];
  d["last_returns"] = last;
  d["config"] = config_dict(cfg);
  d["log"] = log_dict(out + "/log.csv");
  return d;
}

py::object evaluate(const py::handle& source, const std::string& task, const std::string& split,
                    const std::vector<std::string>& morph_names, const std::string& policy,
                    int episodes, uint64_t seed, int threads, int max_episode_steps,
                    const std::string& physics_flag) {
  if (policy != "actor" && policy != "random" && policy != "zero" && policy != "all")
    throw std::invalid_argument("evaluate(policy='" + policy +
                                "'): expected actor, random, zero or all");
  const bool need_actor = policy == "actor" || policy == "all";
  // The actor: an anymorph.Actor, a run directory or an actor file.
  std::string run;
  std::unique_ptr<policy::Network<float>> loaded;
  const policy::Network<float>* actor = actor_network(source);
  if (!actor && !source.is_none()) {
    const std::string path = py::isinstance<py::str>(source)
                                 ? source.cast<std::string>()
                                 : std::string(py::str(source.attr("__fspath__")()));
    if (!fs::exists(path)) {
      PyErr_SetString(PyExc_FileNotFoundError,
                      ("no such run directory or actor file: '" + path + "'").c_str());
      throw py::error_already_set();
    }
    if (fs::is_directory(path)) run = path;
    if (need_actor) loaded = run.empty() ? rl::load_actor_weights(path) : rl::load_policy(path);
    actor = loaded.get();
  }
  if (need_actor && !actor)
    throw std::invalid_argument("evaluate(policy='" + policy +
                                "') needs a run directory, an actor file or an anymorph.Actor");
  const bool has_config = !run.empty() && fs::exists(run + "/config.toml");
  // The bodies: a list, a task's split, or the run's split.
  std::vector<morph::Morphology> morphs;
  if (!morph_names.empty()) {
    for (const auto& n : morph_names) morphs.push_back(*resolve(n).m);
  } else {
    rl::Td3Config cfg;
    if (!task.empty())
      cfg.task = task;
    else if (has_config)
      cfg = rl::read_run_config(run);
    else
      throw std::invalid_argument(
          "evaluate() needs task= (with split=) or morphs=, or a run "
          "directory whose config names them");
    morphs = rl::split_morphologies(cfg, split);
  }
  // The run's physics unless physics= names another (a cross-physics zero-shot test); bullet
  // without a run.
  const sim::Physics physics = rl::choose_physics(physics_flag, has_config ? run : "");
  const std::vector<std::string> policies =
      policy == "all" ? std::vector<std::string>{"actor", "random", "zero"}
                      : std::vector<std::string>{policy};
  py::dict all;
  for (const std::string& pol : policies) {
    rl::EvalOptions opt;
    opt.policy = pol;
    opt.episodes = episodes;
    opt.seed = seed;
    opt.threads = threads;
    opt.max_episode_steps = max_episode_steps;
    opt.physics = physics;
    rl::EvalResult r;
    {
      OmpThreadsGuard guard;
      py::gil_scoped_release nogil;
      omp_set_num_threads(threads);
      r = rl::evaluate(pol == "actor" ? actor : nullptr, morphs, opt);
    }
    r.split = morph_names.empty() ? split : "morphs";
    all[py::str(pol)] = eval_dict(r);
  }
  return policy == "all" ? py::object(all) : py::object(all[py::str(policy)]);
}

// anymorph.reproduce: a run's first steps trained again (or a rerun made already) against its
// log, as `anymorph reproduce` checks it, the comparison as a dict.
py::dict reproduce(const std::string& run, int64_t steps, const std::string& out,
                   const std::string& against) {
  rl::LogMatch m;
  {
    py::gil_scoped_release nogil;
    m = against.empty() ? rl::reproduce_run(run, steps, out) : rl::compare_runs(run, against);
  }
  py::dict d;
  d["reproduced"] = m.departs_at == 0;
  d["rows_compared"] = m.rows_compared;
  d["last_step"] = m.last_step;
  if (m.departs_at > 0) {
    d["departs_at"] = m.departs_at;
    d["step"] = m.step;
    d["column"] = m.column;
    d["run_value"] = m.run_value;
    d["rerun_value"] = m.rerun_value;
  }
  return d;
}

}  // namespace

void init_train(py::module_& m) {
  m.def("_train", &train, py::arg("out"), py::arg("flags"), py::arg("resume") = false,
        py::arg("quiet") = true, py::arg("max_minutes") = 0.0, py::arg("config") = "");
  m.def("_evaluate", &evaluate, py::arg("source"), py::arg("task") = "", py::arg("split") = "test",
        py::arg("morphs") = std::vector<std::string>{}, py::arg("policy") = "actor",
        py::arg("episodes") = 10, py::arg("seed") = 1'000'003, py::arg("threads") = 2,
        py::arg("max_episode_steps") = rl::kBenchmarkEpisodeSteps, py::arg("physics") = "");
  m.def("_reproduce", &reproduce, py::arg("run"), py::arg("steps") = 0, py::arg("out") = "",
        py::arg("against") = "");
  m.def(
      "train_flags",
      [] {
        py::dict d;
        rl::Td3Config c;
        rl::visit_fields(c, [&](const char* name, auto& field, const char* help) {
          d[name] = py::make_tuple(field, help);
        });
        return d;
      },
      "{flag: (default, help)} for anymorph.train, from Td3Config");
}

}  // namespace anymorph::python
