// anymorph._core.CoreVecEnv: Gymnasium's auto-resetting vector env on sim::VecEnv's caller-run
// episodes (start / step_some), every body stepped together on its threads with the GIL released.
// Episode k of env i is seeded as sim::VecEnv seeds its own, so with the benchmark's time limit the
// trajectories are sim::VecEnv::step's (tested against CppVecEnv, that class bound as it is); the
// caller-run episodes let make_vec's shorter time limits end episodes too.
//
// One step: every action is checked and converted (GIL held); then, GIL released, the bodies step,
// an ended episode is recorded and the next one started at once, and each body's observation is
// written as float32 into one new buffer of all bodies' observations, which Python sees as one
// view per body.
#include <cmath>
#include <numeric>
#include <optional>

#include "common.h"
#include "core/rng.h"
#include "sim/vec_env.h"

namespace anymorph::python {

namespace {

// sim::VecEnv::episode_seed, for a vector env of base seed `seed`.
uint64_t episode_seed(uint64_t seed, int i, uint64_t k) {
  using core::splitmix64;
  return splitmix64(splitmix64(seed ^ splitmix64(static_cast<uint64_t>(i))) + k);
}

std::vector<morph::Morphology> bodies_of(const std::vector<MorphHandle>& hs) {
  std::vector<morph::Morphology> ms;
  for (const MorphHandle& h : hs) ms.push_back(*h.m);
  return ms;
}

class CoreVecEnv {
 public:
  CoreVecEnv(const std::vector<MorphHandle>& morphs, const std::string& physics,
             int max_episode_steps, int threads, const std::string& observation)
      : morphs_(morphs), max_steps_(max_episode_steps) {
    if (morphs.empty()) throw std::invalid_argument("make_vec: no morphologies");
    if (max_episode_steps < 1 || max_episode_steps > sim::Rules{}.max_steps)
      throw std::invalid_argument("make_vec: max_episode_steps must be in [1, " +
                                  std::to_string(sim::Rules{}.max_steps) + "], got " +
                                  std::to_string(max_episode_steps));
    vec_.emplace(bodies_of(morphs), threads, 0, parse_physics(physics, observation).options);
    const int n = num_envs();
    offset_.assign(n + 1, 0);
    for (int i = 0; i < n; ++i) offset_[i + 1] = offset_[i] + vec_->env(i).obs_size();
    all_.resize(n);
    std::iota(all_.begin(), all_.end(), 0);
    episodes_.assign(n, 0);
    ep_return_.assign(n, 0);
    ep_length_.assign(n, 0);
    actions_.resize(n);
    results_.resize(n);
    ended_.assign(n, 0);
    final_return_.assign(n, 0);
    final_length_.assign(n, 0);
  }

  int num_envs() const { return int(morphs_.size()); }
  // Frees every body's physics world; the vector env cannot step afterwards.
  void close() { vec_.reset(); }
  sim::VecEnv& vec() {
    if (!vec_) throw std::runtime_error("vector env is closed");
    return *vec_;
  }
  const sim::Env& env(int i) { return vec().env(i); }
  const MorphHandle& morph(int i) const { return morphs_.at(i); }
  uint64_t seed() const { return seed_; }
  uint64_t episodes(int i) const { return episodes_.at(i); }

  // Starts a new episode in every env; a seed restarts the episode counters (episode 0 of each).
  py::list reset(std::optional<uint64_t> seed) {
    sim::VecEnv& v = vec();
    if (seed) {
      seed_ = *seed;
      episodes_.assign(num_envs(), 0);
    }
    py::array_t<float> buf(offset_.back());
    float* out = buf.mutable_data();
    {
      py::gil_scoped_release nogil;
      for (int i = 0; i < num_envs(); ++i) {
        v.start(i, episode_seed(seed_, i, episodes_[i]++));
        ep_return_[i] = 0;
        ep_length_[i] = 0;
        write_obs(i, out);
      }
    }
    started_ = true;
    return views(buf);
  }

  // (obs list, rewards, terminated, truncated, ended, final obs list (None where not ended),
  //  final infos list (None where not ended))
  py::tuple step(const py::sequence& actions) {
    sim::VecEnv& v = vec();
    const int n = num_envs();
    if (py::len(actions) != std::size_t(n))
      throw py::value_error("vector env step: " + std::to_string(py::len(actions)) +
                            " actions for " + std::to_string(n) + " bodies");
    if (!started_) throw std::runtime_error("vector env step() before reset(); call reset() first");
    // Every action checked before any env moves: a bad one leaves every env as it was.
    for (int i = 0; i < n; ++i) {
      const sim::Env& e = v.env(i);
      const std::string who = "body " + std::to_string(i) + " ('" + morphs_[i].m->name + "')";
      const py::array_t<double> a = as_vector(actions[i], e.act_size(), who, "action");
      actions_[i].assign(a.data(), a.data() + a.size());
      for (int u = 0; u < e.act_size(); ++u)
        if (!std::isfinite(actions_[i][u]))
          throw py::value_error(who + ": action value " + std::to_string(u) + " (motor '" +
                                e.model().motor_name[u] + "') is not finite");
    }
    py::array_t<float> buf(offset_.back());
    float* out = buf.mutable_data();
    py::array_t<double> rew(n);
    py::array_t<bool> term(n), trunc(n);
    double* r = rew.mutable_data();
    bool* te = term.mutable_data();
    bool* tr = trunc.mutable_data();
    {
      py::gil_scoped_release nogil;
      v.step_some(all_, actions_, results_);
      for (int i = 0; i < n; ++i) {
        sim::StepResult& res = results_[i];
        ep_return_[i] += res.reward;
        ++ep_length_[i];
        if (!res.terminated && !res.truncated && ep_length_[i] >= max_steps_) {
          res.truncated = true;
          res.reason = "time limit";
        }
        r[i] = res.reward;
        te[i] = res.terminated;
        tr[i] = res.truncated;
        ended_[i] = res.terminated || res.truncated;
        if (ended_[i]) {
          // res.obs stays the final observation; the env starts its next episode at once.
          final_return_[i] = ep_return_[i];
          final_length_[i] = ep_length_[i];
          v.start(i, episode_seed(seed_, i, episodes_[i]++));
          ep_return_[i] = 0;
          ep_length_[i] = 0;
        }
        write_obs(i, out);
      }
    }
    py::list final_obs, final_info;
    bool any = false;
    for (int i = 0; i < n; ++i) {
      if (!ended_[i]) {
        final_obs.append(py::none());
        final_info.append(py::none());
        continue;
      }
      any = true;
      final_obs.append(to_float32(results_[i].obs));
      py::dict info, episode;
      info["reason"] = results_[i].reason;
      if (results_[i].nonfinite) info["nonfinite"] = true;
      episode["r"] = final_return_[i];
      episode["l"] = final_length_[i];
      info["episode"] = episode;
      final_info.append(info);
    }
    return py::make_tuple(views(buf), rew, term, trunc, any, final_obs, final_info);
  }

 private:
  void write_obs(int i, float* out) const {
    vec_->observation_f32(i, {out + offset_[i], offset_[i + 1] - offset_[i]});
  }
  // One view per body into `buf`, each keeping the buffer alive.
  py::list views(const py::array_t<float>& buf) const {
    py::list l;
    float* base = const_cast<float*>(buf.data());
    for (int i = 0; i < num_envs(); ++i)
      l.append(
          py::array_t<float>({py::ssize_t(offset_[i + 1] - offset_[i])}, base + offset_[i], buf));
    return l;
  }

  std::vector<MorphHandle> morphs_;
  int max_steps_;
  std::optional<sim::VecEnv> vec_;   // empty once closed
  std::vector<std::size_t> offset_;  // (n + 1) start of each body's observation in a step's buffer
  std::vector<int> all_;             // 0 .. n-1: step_some steps every body
  uint64_t seed_ = 0;
  bool started_ = false;
  std::vector<uint64_t> episodes_;  // episodes each env has started
  std::vector<double> ep_return_;
  std::vector<int> ep_length_;
  // Per step, reused.
  std::vector<std::vector<double>> actions_;
  std::vector<sim::StepResult> results_;
  std::vector<char> ended_;
  std::vector<double> final_return_;
  std::vector<int> final_length_;
};

}  // namespace

void init_vec_env(py::module_& m) {
  py::class_<CoreVecEnv>(m, "CoreVecEnv", "many environments (use anymorph.make_vec)")
      .def(py::init([](const py::sequence& morphs, const std::string& physics, int max_steps,
                       int threads, const std::string& observation) {
             std::vector<MorphHandle> hs;
             for (const py::handle& h : morphs) hs.push_back(to_morph(h));
             return std::make_unique<CoreVecEnv>(hs, physics, max_steps, threads, observation);
           }),
           py::arg("morphs"), py::arg("physics") = "bullet", py::arg("max_episode_steps") = 1000,
           py::arg("threads") = 2, py::arg("observation") = "benchmark")
      .def("reset", &CoreVecEnv::reset, py::arg("seed") = py::none())
      .def("step", &CoreVecEnv::step, py::arg("actions"))
      .def("close", &CoreVecEnv::close)
      .def_property_readonly("num_envs", [](const CoreVecEnv& v) { return v.num_envs(); })
      .def_property_readonly("seed", &CoreVecEnv::seed)
      .def_property_readonly(
          "observation_layout",
          [](CoreVecEnv& v) { return sim::observation_name(v.env(0).observation_layout()); })
      .def("episodes", &CoreVecEnv::episodes, py::arg("i"), "episodes env i has started")
      .def("morphology", &CoreVecEnv::morph, py::arg("i"))
      .def(
          "ctrl_range",
          [](CoreVecEnv& v, int i) {
            return py::make_tuple(v.env(i).model().ctrl_lo, v.env(i).model().ctrl_hi);
          },
          py::arg("i"))
      .def("obs_size", [](CoreVecEnv& v, int i) { return v.env(i).obs_size(); })
      .def("act_size", [](CoreVecEnv& v, int i) { return v.env(i).act_size(); })
      .def("obs_tokens", [](CoreVecEnv& v, int i) { return to_int64(v.env(i).obs_tokens()); })
      .def("act_tokens", [](CoreVecEnv& v, int i) { return to_int64(v.env(i).act_tokens()); })
      .def_static("episode_seed", &episode_seed, py::arg("seed"), py::arg("i"), py::arg("k"),
                  "the reset seed of env i's episode k (sim::VecEnv's)");

  // The C++ sim::VecEnv as it is, for tests and the speed comparison: list-of-lists actions.
  py::class_<sim::VecEnv>(m, "CppVecEnv", "sim::VecEnv bound as it is (tests, benchmarks)")
      .def(py::init([](const py::sequence& morphs, int threads, uint64_t seed,
                       const std::string& physics) {
             std::vector<morph::Morphology> ms;
             for (const py::handle& h : morphs) ms.push_back(*to_morph(h).m);
             return std::make_unique<sim::VecEnv>(ms, threads, seed,
                                                  parse_physics(physics).options);
           }),
           py::arg("morphs"), py::arg("threads"), py::arg("seed"), py::arg("physics") = "bullet")
      .def("obs", [](const sim::VecEnv& v, int i) { return to_float32(v.obs(i)); })
      .def("episode_seed", &sim::VecEnv::episode_seed)
      .def(
          "step",
          [](sim::VecEnv& v, const std::vector<std::vector<double>>& actions) {
            std::vector<sim::StepResult> res;
            {
              py::gil_scoped_release nogil;
              v.step(actions, res);
            }
            py::list out;
            for (const auto& r : res)
              out.append(py::make_tuple(r.reward, r.terminated, r.truncated));
            return out;
          },
          py::arg("actions"))
      .def(
          "run",
          [](sim::VecEnv& v, const std::vector<std::vector<double>>& actions, int steps) {
            std::vector<sim::StepResult> res;
            py::gil_scoped_release nogil;
            for (int s = 0; s < steps; ++s) v.step(actions, res);
          },
          py::arg("actions"), py::arg("steps"),
          "`steps` steps of the same actions, all in C++ (the speed reference)");
}

}  // namespace anymorph::python
