// anymorph._core.Env: one sim::Env with the Gymnasium contract's checks (reset before step, no
// step after the episode ended, the time limit as truncation) and rgb_array frames. The Python
// class anymorph.Env (python/anymorph/envs.py) wraps it with spaces, seeds and info dicts.
#include <optional>

#include "common.h"
#include "morphologies/library.h"
#include "tools/draw/robot.h"

namespace anymorph::python {

namespace {

class CoreEnv {
 public:
  CoreEnv(MorphHandle h, const std::string& physics, int max_episode_steps,
          const std::string& observation)
      : h_(std::move(h)),
        physics_(parse_physics(physics, observation)),
        max_steps_(max_episode_steps) {
    if (max_episode_steps < 1 || max_episode_steps > sim::Rules{}.max_steps)
      throw std::invalid_argument(
          "morphology '" + h_.m->name + "': max_episode_steps must be in [1, " +
          std::to_string(sim::Rules{}.max_steps) + "] (the benchmark's episodes), got " +
          std::to_string(max_episode_steps));
    env_.emplace(*h_.m, physics_.options);
    obs_tokens_ = to_int64(env_->obs_tokens());
    act_tokens_ = to_int64(env_->act_tokens());
  }

  sim::Env& env() {
    if (!env_) throw std::runtime_error("env '" + h_.m->name + "' is closed");
    return *env_;
  }
  const MorphHandle& morph() const { return h_; }
  const std::string& physics() const { return physics_.name; }
  int max_episode_steps() const { return max_steps_; }
  py::array_t<int64_t> obs_tokens() const { return obs_tokens_; }
  py::array_t<int64_t> act_tokens() const { return act_tokens_; }

  py::array_t<float> reset(uint64_t seed) {
    sim::Env& e = env();
    {
      py::gil_scoped_release nogil;
      e.reset(seed);
    }
    started_ = true;
    done_ = false;
    ended_.clear();
    return to_float32(e.observation());
  }

  // (obs, reward, terminated, truncated, reason, nonfinite)
  py::tuple step(const py::handle& action) {
    sim::Env& e = env();
    const std::string& name = h_.m->name;
    const py::array_t<double> a = as_vector(action, e.act_size(), name, "action");
    if (!started_)
      throw std::runtime_error("step() on '" + name + "' before reset(); call reset() first");
    if (done_)
      throw std::runtime_error("step() on '" + name + "' after its episode ended (" + ended_ +
                               "); call reset()");
    {
      py::gil_scoped_release nogil;
      e.step({a.data(), std::size_t(a.size())}, res_);
    }
    if (!res_.terminated && !res_.truncated && e.elapsed_steps() >= max_steps_) {
      res_.truncated = true;
      res_.reason = "time limit";
    }
    done_ = res_.terminated || res_.truncated;
    if (done_)
      ended_ = (res_.terminated ? "terminated at step " : "truncated at step ") +
               std::to_string(e.elapsed_steps()) + ": " + res_.reason;
    return py::make_tuple(to_float32(res_.obs), res_.reward, res_.terminated, res_.truncated,
                          res_.reason, res_.nonfinite);
  }

  // (height, width, 3) uint8; the camera's scale is fitted to the model pose at the first frame
  // of a size and then kept, so the robot's size stays the same through an episode.
  py::array_t<uint8_t> render(int width, int height) {
    sim::Env& e = env();
    if (!cam_ || cam_w_ != width || cam_h_ != height) {
      const draw::Scene pose = draw::robot_scene(*h_.m, draw::model_pose(*h_.m), false);
      // Room for the robot to rise, lean and fall: fit it to 70% of the frame, ground kept low.
      draw::Camera c = draw::fit_camera({pose}, int(width * 0.7), int(height * 0.7));
      c.ground_px += 0.2 * height;
      cam_ = c;
      cam_w_ = width;
      cam_h_ = height;
    }
    const draw::Scene s = draw::robot_scene(*h_.m, e.body_kinematics(), false);
    py::array_t<uint8_t> img({py::ssize_t(height), py::ssize_t(width), py::ssize_t(3)});
    unsigned char* px = img.mutable_data();
    {
      py::gil_scoped_release nogil;
      draw::render_rgb(s, *cam_, width, height, px);
    }
    return img;
  }

  void close() { env_.reset(); }
  bool closed() const { return !env_; }

 private:
  MorphHandle h_;
  PhysicsChoice physics_;
  int max_steps_;
  std::optional<sim::Env> env_;  // empty once closed
  py::array_t<int64_t> obs_tokens_, act_tokens_;
  bool started_ = false, done_ = false;
  std::string ended_;  // how the episode ended, for the error of a step after it
  sim::StepResult res_;
  std::optional<draw::Camera> cam_;
  int cam_w_ = 0, cam_h_ = 0;
};

}  // namespace

void init_env(py::module_& m) {
  py::class_<CoreEnv>(m, "CoreEnv", "one environment (use anymorph.make)")
      .def(py::init([](const py::handle& morph, const std::string& physics, int max_steps,
                       const std::string& observation) {
             return std::make_unique<CoreEnv>(to_morph(morph), physics, max_steps, observation);
           }),
           py::arg("morph"), py::arg("physics") = "bullet", py::arg("max_episode_steps") = 1000,
           py::arg("observation") = "benchmark")
      .def("reset", &CoreEnv::reset, py::arg("seed"))
      .def("step", &CoreEnv::step, py::arg("action"))
      .def("render", &CoreEnv::render, py::arg("width") = 640, py::arg("height") = 420)
      .def("close", &CoreEnv::close)
      .def_property_readonly("closed", &CoreEnv::closed)
      .def_property_readonly("morphology", &CoreEnv::morph)
      .def_property_readonly("name", [](CoreEnv& e) { return e.morph().m->name; })
      .def_property_readonly("physics", &CoreEnv::physics)
      .def_property_readonly(
          "observation_layout",
          [](CoreEnv& e) { return sim::observation_name(e.env().observation_layout()); })
      .def_property_readonly("max_episode_steps", &CoreEnv::max_episode_steps)
      .def_property_readonly("obs_size", [](CoreEnv& e) { return e.env().obs_size(); })
      .def_property_readonly("act_size", [](CoreEnv& e) { return e.env().act_size(); })
      .def_property_readonly("obs_tokens", &CoreEnv::obs_tokens)
      .def_property_readonly("act_tokens", &CoreEnv::act_tokens)
      .def_property_readonly("ctrl_low", [](CoreEnv& e) { return e.env().model().ctrl_lo; })
      .def_property_readonly("ctrl_high", [](CoreEnv& e) { return e.env().model().ctrl_hi; })
      .def_property_readonly("motor_names", [](CoreEnv& e) { return e.env().model().motor_name; })
      .def_property_readonly("dt", [](CoreEnv& e) { return e.env().model().rules.dt(); })
      .def_property_readonly("elapsed_steps", [](CoreEnv& e) { return e.env().elapsed_steps(); })
      .def_property_readonly(
          "observation", [](CoreEnv& e) { return to_float32(e.env().observation()); },
          "the current observation (a new float32 array)")
      .def_property_readonly("q", [](CoreEnv& e) {
        const auto q = e.env().q();
        return std::vector<double>(q.begin(), q.end());
      });
}

}  // namespace anymorph::python
