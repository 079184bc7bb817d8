// anymorph robustness / attention / plot / render / experiment: the paper's experiments on a
// user's own runs, and their pictures.
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <sstream>
#include <type_traits>

#include "commands.h"
#include "draw/draw.h"
#include "draw/figures.h"
#include "draw/robot.h"
#include "morphologies/library.h"
#include "rl/attention_map.h"
#include "rl/episode.h"
#include "rl/evaluate.h"
#include "rl/experiment.h"
#include "rl/results_page.h"
#include "rl/robustness.h"
#include "rl/run_io.h"
#include "rl/trainer.h"

namespace anymorph::tools {

namespace {

namespace fs = std::filesystem;

std::vector<uint64_t> parse_seeds(const std::string& text, const std::string& what) {
  std::vector<uint64_t> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::size_t used = 0;
    unsigned long long v = 0;
    try {
      v = std::stoull(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != item.size() || item[0] == '-')
      throw std::invalid_argument(what + ": '" + item + "' is not a non-negative integer seed");
    out.push_back(v);
  }
  if (out.empty()) throw std::invalid_argument(what + ": no seeds given");
  return out;
}

bool ends_with(const std::string& s, const std::string& tail) {
  return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

std::string stem_of(const std::string& png) {
  return png.substr(0, png.size() - 4);
}

void require_png(const std::string& path, const std::string& flag) {
  if (!ends_with(path, ".png"))
    throw std::invalid_argument(flag + " " + path + ": the picture must be a .png file");
}

void make_parent(const std::string& path) {
  const fs::path p = fs::path(path).parent_path();
  if (!p.empty()) fs::create_directories(p);
}

bool on_path(const std::string& tool) {
  return std::system(("command -v " + tool + " >/dev/null 2>&1").c_str()) == 0;
}

std::string shell_quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// Every Td3Config field as a pass-through flag of `experiment`, except the two the driver sets per
// run (model from --models, seed from --seeds).
struct PassThroughFlags {
  std::map<std::string, CLI::Option*> opts;
  void add(CLI::App& cmd) {
    rl::Td3Config defaults;
    rl::visit_fields(defaults, [&](const char* name, const auto& v, const char* help) {
      using T = std::decay_t<decltype(v)>;
      if (std::string(name) == "model" || std::string(name) == "seed") return;
      if constexpr (std::is_same_v<T, std::vector<std::string>>) {
        opts[name] = add_list_flag(cmd, name, help);
      } else {
        std::ostringstream d;
        d << std::boolalpha << v;
        opts[name] = cmd.add_option(flag_name(name))
                         ->description(std::string(help) + " (default " + d.str() + ")");
      }
    });
  }
  rl::Td3Config resolve() const {
    rl::Td3Config cfg;
    rl::visit_fields(cfg, [&](const char* name, auto& v, const char*) {
      using T = std::decay_t<decltype(v)>;
      const auto it = opts.find(name);
      if (it != opts.end() && it->second->count() > 0) v = it->second->template as<T>();
    });
    return cfg;
  }
};

void print_robustness(const rl::RobustnessResult& r) {
  std::printf("%-26s %6s", "morphology", "N_S");
  for (double f : r.fractions) {
    char head[32];
    std::snprintf(head, sizeof head, "c=%.3g", f);
    std::printf(" %8s", head);
  }
  std::printf(" %9s\n", "AUC");
  for (const auto& m : r.morphs) {
    std::printf("%-26s %6d", m.name.c_str(), m.n_s);
    for (double v : m.mean) std::printf(" %8.1f", v);
    std::printf(" %9.1f\n", m.auc_ci.mean);
  }
  std::printf("%-26s %6s", "mean AUC over morphologies", "");
  for (std::size_t i = 0; i < r.fractions.size(); ++i) std::printf(" %8s", "");
  std::printf(" %9.1f\n", r.auc.mean);
}

// anymorph robustness: return against the fraction of the most attended sensors corrupted.
void add_robustness_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand(
      "robustness",
      "Sensor-corruption experiment: return against the fraction of the most "
      "attended sensors replaced by N(0,1) noise, and the area under that curve");
  struct Args {
    std::string run, split = "train", fractions, seeds = "0", out, physics;
    int threads = 2;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--run", a->run, "run directory")->required();
  cmd->add_option("--split", a->split, "train or test morphologies")
      ->capture_default_str()
      ->check(CLI::IsMember({"train", "test"}));
  cmd->add_option("--fractions", a->fractions,
                  "corruption fractions, increasing, from 0 "
                  "(default 0,0.1,...,1)");
  cmd->add_option("--seeds", a->seeds,
                  "episode seeds: one deterministic episode per "
                  "morphology per seed")
      ->capture_default_str();
  cmd->add_option("--threads", a->threads, "threads")->capture_default_str();
  cmd->add_option("--out", a->out, "output directory (default: the run directory)");
  add_physics_option(cmd, a->physics, "default: the run's");
  cmd->callback([a]() {
    const rl::Td3Config cfg = rl::read_run_config(a->run);
    const std::unique_ptr<policy::Network<float>> actor = rl::load_policy(a->run);
    rl::RobustnessOptions opt;
    opt.physics = rl::choose_physics(a->physics, a->run);
    if (!a->fractions.empty()) opt.fractions = rl::parse_fractions(a->fractions, "--fractions");
    opt.seeds = parse_seeds(a->seeds, "--seeds");
    opt.max_episode_steps = rl::kBenchmarkEpisodeSteps;
    opt.threads = a->threads;
    omp_set_num_threads(a->threads);
    rl::RobustnessResult r = rl::robustness(*actor, rl::split_morphologies(cfg, a->split), opt);
    if (r.order_by != "cross-attention")
      std::printf("note: the %s model has no cross-attention: sensors corrupted in a %s order\n",
                  cfg.model.c_str(), r.order_by.c_str());
    r.split = a->split;
    const std::string dir = a->out.empty() ? a->run : a->out;
    fs::create_directories(dir);
    const std::string base = dir + "/robustness_" + a->split;
    rl::write_text_file(base + ".csv", rl::robustness_csv(r));
    rl::write_text_file(base + ".json", rl::robustness_json(r) + "\n");
    draw::plot_robustness(r,
                          "Robustness to sensor corruption (" + a->split + " split, " +
                              std::to_string(opt.seeds.size()) + " episode" +
                              (opt.seeds.size() > 1 ? "s" : "") + " per body)",
                          base + ".png");
    print_robustness(r);
    std::printf("wrote %s.csv, %s.json, %s.png\n", base.c_str(), base.c_str(), base.c_str());
  });
}

// anymorph attention: the last decoder layer's cross-attention over one episode, as a heat map.
void add_attention_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand(
      "attention",
      "Heat map of the maximum over one deterministic episode of the last decoder "
      "layer's cross-attention, motors x sensors (+ the numbers as CSV)");
  struct Args {
    std::string run, morph, out, physics;
    uint64_t seed = 0;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--run", a->run, "run directory")->required();
  cmd->add_option("--morph", a->morph, "morphology name or MJCF path")->required();
  cmd->add_option("--out", a->out,
                  "picture (default RUN/attention_<morph>.png); the CSV goes "
                  "next to it");
  cmd->add_option("--seed", a->seed, "episode seed")->capture_default_str();
  add_physics_option(cmd, a->physics, "default: the run's");
  cmd->callback([a]() {
    const rl::Td3Config cfg = rl::read_run_config(a->run);
    if (cfg.model != "anymorph")
      throw std::invalid_argument("attention maps are AnyMorph's cross-attention: " + a->run +
                                  " is a " + cfg.model + " run, which has none");
    const std::unique_ptr<policy::Network<float>> actor = rl::load_policy(a->run);
    const morph::Morphology m = morph::resolve_morphology(a->morph);
    const std::string out = a->out.empty() ? a->run + "/attention_" + m.name + ".png" : a->out;
    require_png(out, "--out");
    make_parent(out);
    const rl::AttentionMap am = rl::attention_map(*actor, m, rl::choose_physics(a->physics, a->run),
                                                  a->seed, rl::kBenchmarkEpisodeSteps);
    rl::write_text_file(stem_of(out) + ".csv", rl::attention_csv(am));
    draw::plot_attention(am, out);
    std::printf("%s: %d motors x %d sensors, return %.1f over %d steps\nwrote %s and %s.csv\n",
                am.morph.c_str(), am.n_a, am.n_s, am.ret, am.length, out.c_str(),
                stem_of(out).c_str());
  });
}

// anymorph plot: training curves and zero-shot bars of a user's runs.
void add_plot_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand(
      "plot",
      "Training curves (95% band over seeds of runs sharing a config) and zero-shot "
      "bars with 95% confidence intervals, as PNG");
  struct Args {
    std::vector<std::string> runs;
    std::string out, physics;
    int episodes = 10, threads = 2;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--runs", a->runs, "run directories, comma-separated")
      ->required()
      ->delimiter(',');
  cmd->add_option("--out", a->out, "output directory (default: FIRST_RUN/plots)");
  cmd->add_option("--episodes", a->episodes,
                  "zero-shot episodes per body for runs not yet "
                  "evaluated")
      ->capture_default_str();
  cmd->add_option("--threads", a->threads, "threads")->capture_default_str();
  add_physics_option(cmd, a->physics, "of the zero-shot bars; default: each run's own");
  cmd->callback([a]() {
    omp_set_num_threads(a->threads);
    const std::string out = a->out.empty() ? a->runs.at(0) + "/plots" : a->out;
    std::vector<std::string> notes;
    for (const auto& f : draw::plot_runs(a->runs, out, a->episodes, a->threads, &notes, a->physics))
      std::printf("wrote %s\n", f.c_str());
    for (const auto& n : notes) std::printf("note: %s\n", n.c_str());
  });
}

// An animation is a convenience: made from out/frame_*.png when ffmpeg or ImageMagick is
// installed, never required.
void write_gif(const std::string& out, double fps) {
  const std::string gif = out + "/episode.gif";
  std::string c;
  if (on_path("ffmpeg")) {
    c = "ffmpeg -loglevel error -y -framerate " + std::to_string(fps) + " -i " +
        shell_quote(out + "/frame_%04d.png") + " " + shell_quote(gif);
  } else if (on_path("convert")) {
    c = "convert -delay " + std::to_string(std::max(1, int(std::lround(100 / fps)))) + " -loop 0 " +
        shell_quote(out) + "/frame_*.png " + shell_quote(gif);
  }
  if (c.empty()) {
    std::printf("note: no ffmpeg or ImageMagick convert installed: no GIF\n");
  } else if (std::system((c + " >/dev/null 2>&1").c_str()) == 0 && fs::exists(gif)) {
    std::printf("wrote %s\n", gif.c_str());
  } else {
    std::printf("note: %s failed, no GIF; the PNG frames are in %s/\n",
                c.substr(0, c.find(' ')).c_str(), out.c_str());
  }
}

// anymorph render: a morphology's side view, or frames of an episode of an actor.
void add_render_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand(
      "render",
      "Side view (x-z) of a morphology as simulated; with --run, frames of a "
      "deterministic episode as a strip (FILE.png) or a directory of PNGs (+ GIF)");
  struct Args {
    std::string morph, run, weights, out, physics;
    bool names = false;
    int frames = 8, cols = 4, every = 2;
    uint64_t seed = 0;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--morph", a->morph, "morphology name or MJCF path")->required();
  auto* run_opt = cmd->add_option("--run", a->run, "run directory: draw an episode of its actor");
  cmd->add_option("--weights", a->weights, "actor safetensors: draw an episode of it")
      ->excludes(run_opt);
  cmd->add_option("--out", a->out,
                  "FILE.png, or a directory for one PNG per frame "
                  "(default <morph>.png)");
  cmd->add_flag("--names", a->names, "write the body names on the bodies");
  cmd->add_option("--frames", a->frames, "frames in a strip")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  cmd->add_option("--cols", a->cols, "frames per row of a strip")
      ->capture_default_str()
      ->check(CLI::Range(1, 16));
  cmd->add_option("--every", a->every, "steps between frames in a directory")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  cmd->add_option("--seed", a->seed, "episode seed")->capture_default_str();
  add_physics_option(cmd, a->physics, "of the episode; default: the run's, else bullet");
  cmd->callback([a]() {
    const morph::Morphology m = morph::resolve_morphology(a->morph);
    const std::string out = a->out.empty() ? m.name + ".png" : a->out;
    if (a->run.empty() && a->weights.empty()) {
      require_png(out, "--out");
      make_parent(out);
      draw::save_scene(draw::robot_scene(m, draw::model_pose(m), a->names),
                       m.name + " (model pose)", out);
      std::printf("wrote %s\n", out.c_str());
      return;
    }
    const std::unique_ptr<policy::Network<float>> actor =
        a->run.empty() ? rl::load_actor_weights(a->weights) : rl::load_policy(a->run);
    rl::EpisodeOptions eo;
    eo.seed = a->seed;
    eo.max_steps = rl::kBenchmarkEpisodeSteps;
    eo.frame_every = 1;
    eo.physics = rl::choose_physics(a->physics, a->run);
    const rl::EpisodeTrace tr = rl::run_episode(*actor, m, eo);
    auto scene = [&](std::size_t i) {
      draw::Scene s = draw::robot_scene(m, tr.frames[i], a->names);
      char buf[64];
      std::snprintf(buf, sizeof buf, "t = %.2f s", tr.frame_steps[i] * tr.dt);
      s.caption = buf;
      return s;
    };
    char title[256];
    std::snprintf(title, sizeof title, "%s, seed %llu: return %.1f, %d steps (%s)", m.name.c_str(),
                  (unsigned long long)a->seed, tr.ret, tr.length, tr.end_reason.c_str());
    if (ends_with(out, ".png")) {
      const int n = std::min<int>(a->frames, int(tr.frames.size()));
      std::vector<draw::Scene> frames;
      for (int k = 0; k < n; ++k)
        frames.push_back(scene(n == 1 ? 0 : std::size_t(k) * (tr.frames.size() - 1) / (n - 1)));
      make_parent(out);
      draw::save_strip(frames, title, out, a->cols);
      std::printf("wrote %s (%d frames of %d steps)\n", out.c_str(), n, tr.length);
      return;
    }
    fs::create_directories(out);
    std::vector<draw::Scene> frames;
    for (std::size_t i = 0; i < tr.frames.size(); i += std::size_t(a->every))
      frames.push_back(scene(i));
    const auto files = draw::save_frames(frames, title, out);
    std::printf("wrote %zu frames to %s/\n", files.size(), out.c_str());
    write_gif(out, 1.0 / (tr.dt * a->every));
  });
}

// The experiment's pictures of its finished cells, paths relative to opt.out_dir: training
// curves, zero-shot bars and the robustness curves of every model.
std::vector<std::string> experiment_pictures(const rl::ExperimentOptions& opt,
                                             const rl::ExperimentResult& r) {
  std::vector<std::string> runs;
  for (const auto& c : r.runs)
    if (c.finished) runs.push_back(c.dir);
  if (runs.empty()) return std::vector<std::string>{};
  const std::string dir = opt.out_dir + "/plots";
  std::vector<std::string> notes;
  std::vector<std::string> files =
      draw::plot_runs(runs, dir, opt.eval_episodes, opt.base.threads, &notes);
  std::vector<std::string> models;
  std::vector<std::vector<rl::RobustnessResult>> robust;
  for (const auto& c : r.runs) {
    if (!c.finished || c.robust.morphs.empty()) continue;
    auto it = std::find(models.begin(), models.end(), c.model);
    if (it == models.end()) {
      models.push_back(c.model);
      robust.emplace_back();
      it = models.end() - 1;
    }
    robust[std::size_t(it - models.begin())].push_back(c.robust);
  }
  if (!models.empty()) {
    files.push_back(dir + "/robustness.png");
    draw::plot_robustness_models(
        models, robust, "Robustness to sensor corruption (training morphologies)", files.back());
  }
  std::vector<std::string> rel;
  for (const auto& f : files) rel.push_back(fs::relative(f, opt.out_dir).string());
  return rel;
}

// anymorph experiment: model x seed cells, their evaluation, plots and summary.md.
void add_experiment_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand(
      "experiment",
      "Train (or resume) model x seed cells into OUT/<model>/seed<k>/, evaluate finished cells "
      "on the training and held-out bodies beside the random and zero policies, plots, and "
      "OUT/summary.md over every cell under OUT");
  struct Args {
    std::string out, seeds = "0,1,2,3", fractions;
    std::vector<std::string> models{"anymorph"};
    int episodes = 10;
    double max_minutes = 0;
    bool quiet = false, no_robustness = false, summary_only = false;
  };
  auto a = std::make_shared<Args>();
  auto flags = std::make_shared<PassThroughFlags>();
  flags->add(*cmd);
  cmd->add_option("--out", a->out, "experiment directory")->required();
  cmd->add_option("--seeds", a->seeds, "training seeds")->capture_default_str();
  cmd->add_option("--models", a->models,
                  "policy families, comma-separated: anymorph, amorpheus, smp")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--episodes", a->episodes,
                  "deterministic episodes per body, every split and policy")
      ->capture_default_str();
  cmd->add_option("--max-minutes", a->max_minutes,
                  "wall-time limit of this invocation: the running cell is checkpointed and "
                  "left unevaluated; the same command continues it (0: no limit)");
  cmd->add_flag("--no-robustness", a->no_robustness, "skip the corruption experiment");
  cmd->add_option("--fractions", a->fractions, "corruption fractions (default 0,0.1,...,1)");
  cmd->add_flag("--quiet", a->quiet, "no progress lines");
  cmd->add_flag("--summary-only", a->summary_only,
                "train and evaluate nothing: rebuild OUT/summary.md and OUT/plots from the cells "
                "already under OUT (a folder of collected cells; only --threads and --episodes "
                "apply)");
  cmd->callback([a, flags]() {
    rl::ExperimentOptions opt;
    opt.base = flags->resolve();
    opt.models = a->models;
    opt.seeds = parse_seeds(a->seeds, "--seeds");
    opt.out_dir = a->out;
    opt.eval_episodes = a->episodes;
    opt.max_minutes = a->max_minutes;
    opt.robustness = !a->no_robustness;
    if (!a->fractions.empty()) opt.fractions = rl::parse_fractions(a->fractions, "--fractions");
    opt.quiet = a->quiet;
    omp_set_num_threads(opt.base.threads);
    auto pictures = [](const rl::ExperimentResult& r) { return experiment_pictures(r.opt, r); };
    const rl::ExperimentResult r = a->summary_only ? rl::summarize_experiment(opt, pictures)
                                                   : rl::run_experiment(opt, pictures);
    int finished = 0;
    for (const auto& c : r.runs) finished += c.finished;
    std::printf("%zu cells under %s (%d finished); wrote %s/summary.md and %zu pictures\n",
                r.runs.size(), opt.out_dir.c_str(), finished, opt.out_dir.c_str(),
                r.pictures.size());
  });
}

// anymorph results: the learning table over every experiment directory under a root.
void add_results_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand(
      "results",
      "One page over every task under ROOT (ROOT/<task>/ as `anymorph experiment --out` wrote "
      "it): returns per task x model beside random and zero, the paper's ordering, the cost and "
      "each row's command; written to ROOT/results.md, with two overview bar charts beside it "
      "(ROOT/training_return.png, ROOT/zero_shot_return.png)");
  auto root = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto title = std::make_shared<std::string>("The learning table");
  cmd->add_option("--root", *root, "directory holding one experiment directory per task")
      ->required();
  cmd->add_option("--out", *out, "page to write (default ROOT/results.md)");
  cmd->add_option("--title", *title, "the page's heading")->capture_default_str();
  cmd->callback([root, out, title]() {
    const std::vector<rl::TaskCells> tasks = rl::collect_tasks(*root);
    const std::string path = out->empty() ? *root + "/results.md" : *out;
    draw::plot_results(tasks, *root);
    rl::write_text_file(path, rl::results_page(tasks, *title));
    std::size_t cells = 0;
    for (const auto& t : tasks) cells += t.cells.size();
    std::printf("%zu tasks, %zu cells under %s; wrote %s\n", tasks.size(), cells, root->c_str(),
                path.c_str());
  });
}

}  // namespace

void add_experiment_commands(CLI::App& app) {
  add_robustness_command(app);
  add_attention_command(app);
  add_plot_command(app);
  add_render_command(app);
  add_experiment_command(app);
  add_results_command(app);
}

}  // namespace anymorph::tools
