#include "rl/experiment.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "morphologies/tasks.h"
#include "policy/models/families.h"
#include "rl/plots_data.h"
#include "rl/run_io.h"

namespace anymorph::rl {

namespace fs = std::filesystem;

const std::vector<std::string>& known_models() {
  return policy::network_families();
}

namespace {

void check_options(const ExperimentOptions& opt) {
  if (opt.out_dir.empty()) throw std::invalid_argument("experiment: --out is required");
  if (opt.models.empty()) throw std::invalid_argument("experiment: --models is empty");
  if (opt.seeds.empty()) throw std::invalid_argument("experiment: --seeds is empty");
  for (const auto& m : opt.models)
    if (std::find(known_models().begin(), known_models().end(), m) == known_models().end()) {
      std::string k;
      for (const auto& n : known_models()) k += (k.empty() ? "" : ", ") + n;
      throw std::invalid_argument("experiment: unknown model '" + m + "' (known: " + k + ")");
    }
  // cell_config gives the baselines their own critics, so there --critic would be ignored.
  const bool has_anymorph =
      std::find(opt.models.begin(), opt.models.end(), "anymorph") != opt.models.end();
  if (!has_anymorph && !opt.base.critic.empty() && opt.base.critic != "auto")
    throw std::invalid_argument(
        "experiment: --critic " + opt.base.critic +
        " chooses the AnyMorph actor's critic, and --models has no "
        "anymorph; the baselines keep their own critics (to train a "
        "baseline under another critic: anymorph train --model M --critic C)");
  for (std::size_t i = 0; i < opt.seeds.size(); ++i)
    for (std::size_t j = 0; j < i; ++j)
      if (opt.seeds[i] == opt.seeds[j])
        throw std::invalid_argument("experiment: seed " + std::to_string(opt.seeds[i]) +
                                    " is listed twice");
  if (opt.eval_episodes < 1) throw std::invalid_argument("experiment: --episodes must be >= 1");
  if (!(opt.max_minutes >= 0))  // NaN too
    throw std::invalid_argument("experiment: --max-minutes must be 0 (no limit) or more");
}

std::string cell_dir(const std::string& out, const std::string& model, uint64_t seed) {
  return out + "/" + model + "/seed" + std::to_string(seed);
}

// The configuration of one cell: --critic is the AnyMorph actor's; the baselines keep their own
// critics, as in the paper (an SMP actor under Amorpheus's critic is not SMP).
Td3Config cell_config(const ExperimentOptions& opt, const std::string& model, uint64_t seed) {
  Td3Config cfg = opt.base;
  cfg.model = model;
  if (model != "anymorph") cfg.critic = "auto";
  cfg.seed = seed;
  return cfg;
}

void evaluate_to(const policy::Network<float>* actor, const Td3Config& cfg,
                 const std::string& split, const std::string& policy, int episodes,
                 const std::string& path) {
  EvalOptions eo;
  eo.policy = policy;
  eo.episodes = episodes;
  eo.threads = cfg.threads;
  eo.physics = resolve(cfg).physics;
  EvalResult r = evaluate(actor, split_morphologies(cfg, split), eo);
  r.split = split;
  write_text_file(path, eval_json(r) + "\n");
}

// A finished cell's evaluations: actor on both splits, the corruption curves on the training one;
// with validation bodies, the actor on those and the best-on-validation actor on every split.
// Files already there are kept, so a rerun of the command only fills in what is missing.
void evaluate_cell(const ExperimentOptions& opt, const Td3Config& cfg, const std::string& dir) {
  const std::unique_ptr<policy::Network<float>> actor = load_policy(dir);
  for (const std::string split : {"train", "test"}) {
    const std::string path = dir + "/eval_" + split + "_actor.json";
    if ((split == "train" || has_test_split(cfg)) && !fs::exists(path))
      evaluate_to(actor.get(), cfg, split, "actor", opt.eval_episodes, path);
  }
  if (!cfg.validation.empty()) {
    const std::string path = dir + "/eval_validation_actor.json";
    if (!fs::exists(path))
      evaluate_to(actor.get(), cfg, "validation", "actor", opt.eval_episodes, path);
    const std::string best_file = dir + "/actor_best_val.safetensors";
    if (!fs::exists(best_file))
      throw std::runtime_error(dir + " was trained with --validation but has no " + best_file);
    const std::unique_ptr<policy::Network<float>> best = load_actor_weights(best_file);
    for (const std::string split : {"validation", "train", "test"}) {
      const std::string best_path = dir + "/eval_" + split + "_best_val.json";
      if ((split != "test" || has_test_split(cfg)) && !fs::exists(best_path))
        evaluate_to(best.get(), cfg, split, "actor", opt.eval_episodes, best_path);
    }
  }
  if (opt.robustness && !fs::exists(dir + "/robustness_train.csv")) {
    RobustnessOptions ro;
    ro.fractions = opt.fractions;
    ro.seeds = {1'000'003 + cfg.seed};  // one deterministic episode per morphology per seed
    ro.threads = cfg.threads;
    ro.physics = resolve(cfg).physics;
    RobustnessResult rr = robustness(*actor, training_morphologies(cfg), ro);
    rr.split = "train";
    write_text_file(dir + "/robustness_train.json", robustness_json(rr) + "\n");
    write_text_file(dir + "/robustness_train.csv", robustness_csv(rr));
  }
}

// The random and zero policies do not depend on the model or seed: evaluated once per task.
void evaluate_baselines(const ExperimentOptions& opt) {
  const std::string dir = opt.out_dir + "/baselines";
  fs::create_directories(dir);
  for (const std::string split : {"train", "test"})
    for (const std::string policy : {"random", "zero"}) {
      const std::string path = dir + "/eval_" + split + "_" + policy + ".json";
      if ((split == "train" || has_test_split(opt.base)) && !fs::exists(path))
        evaluate_to(nullptr, opt.base, split, policy, opt.eval_episodes, path);
    }
}

}  // namespace

EvalSummary read_eval_summary(const std::string& path) {
  EvalSummary s;
  if (!fs::exists(path)) return s;
  const EvalFile e = read_eval_json(path);
  s.present = true;
  s.morphs = e.morphs;
  std::vector<double> pooled;
  for (const auto& rets : e.returns) {
    double m = 0;
    for (double r : rets) m += r / double(rets.size());
    s.morph_means.push_back(m);
    s.overall += m / double(e.returns.size());
    pooled.insert(pooled.end(), rets.begin(), rets.end());
  }
  s.episodes = mean_ci95(pooled);
  return s;
}

std::vector<CellRun> collect_cells(const std::string& out_dir) {
  std::vector<CellRun> cells;
  if (!fs::is_directory(out_dir)) return cells;
  std::vector<fs::path> dirs;
  for (const auto& m : fs::directory_iterator(out_dir)) {
    if (!m.is_directory()) continue;
    for (const auto& s : fs::directory_iterator(m.path()))
      if (s.is_directory() && s.path().filename().string().rfind("seed", 0) == 0 &&
          fs::exists(s.path() / "config.toml"))
        dirs.push_back(s.path());
  }
  for (const fs::path& d : dirs) {
    CellRun c;
    c.dir = d.string();
    const Td3Config cfg = read_run_config(c.dir);
    c.model = cfg.model;
    c.seed = cfg.seed;
    c.total_steps = cfg.total_steps;
    if (fs::exists(d / "log.csv")) {
      const LogTable t = read_log((d / "log.csv").string());
      const int cs = t.column("step"), cw = t.column("wall_s");
      if (!t.rows.empty() && cs >= 0) c.env_steps = int64_t(t.rows.back()[cs]);
      if (!t.rows.empty() && cw >= 0) c.wall_s = t.rows.back()[cw];
    }
    c.finished = c.env_steps >= c.total_steps && fs::exists(d / "actor.safetensors");
    c.train = read_eval_summary(c.dir + "/eval_train_actor.json");
    c.test = read_eval_summary(c.dir + "/eval_test_actor.json");
    c.validation = read_eval_summary(c.dir + "/eval_validation_actor.json");
    c.best_validation = read_eval_summary(c.dir + "/eval_validation_best_val.json");
    c.best_train = read_eval_summary(c.dir + "/eval_train_best_val.json");
    c.best_test = read_eval_summary(c.dir + "/eval_test_best_val.json");
    if (fs::exists(d / "validation.csv")) {
      const LogTable v = read_log((d / "validation.csv").string());
      const int cs = v.column("step"), cb = v.column("best");
      for (const auto& row : v.rows)
        if (cs >= 0 && cb >= 0 && row[cb] == 1) c.best_val_step = int64_t(row[cs]);
    }
    c.builds = read_builds((d / "sessions.csv").string());
    if (fs::exists(d / "robustness_train.csv")) {
      c.robust = read_robustness_csv((d / "robustness_train.csv").string());
      c.robust.split = "train";
      c.robust.order_by = c.model == "anymorph" ? "cross-attention" : "random";
    }
    cells.push_back(std::move(c));
  }
  // Models in the order known_models() lists them, then by seed.
  auto rank = [](const std::string& m) {
    const auto& k = known_models();
    return std::find(k.begin(), k.end(), m) - k.begin();
  };
  std::sort(cells.begin(), cells.end(), [&](const CellRun& a, const CellRun& b) {
    return std::pair(rank(a.model), a.seed) < std::pair(rank(b.model), b.seed);
  });
  return cells;
}

Baselines read_baselines(const std::string& out_dir) {
  const std::string b = out_dir + "/baselines/eval_";
  return {read_eval_summary(b + "train_random.json"), read_eval_summary(b + "train_zero.json"),
          read_eval_summary(b + "test_random.json"), read_eval_summary(b + "test_zero.json")};
}

namespace {

// Reads the baselines under res.opt.out_dir, draws the pictures and writes summary.md over
// res.runs (every cell there).
ExperimentResult write_summary(ExperimentResult res, const PictureMaker& pictures) {
  res.baselines = read_baselines(res.opt.out_dir);
  if (pictures) res.pictures = pictures(res);
  write_text_file(res.opt.out_dir + "/summary.md", summary_markdown(res));
  return res;
}

}  // namespace

ExperimentResult run_experiment(const ExperimentOptions& opt, const PictureMaker& pictures) {
  check_options(opt);
  fs::create_directories(opt.out_dir);
  const auto t0 = std::chrono::steady_clock::now();
  auto minutes_left = [&] {
    const double used =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / 60;
    return opt.max_minutes - used;
  };
  bool started = false;
  for (const std::string& model : opt.models)
    for (uint64_t seed : opt.seeds) {
      const Td3Config cfg = cell_config(opt, model, seed);
      TrainOptions to;
      to.out_dir = cell_dir(opt.out_dir, model, seed);
      to.quiet = opt.quiet;
      to.resume = fs::exists(to.out_dir + "/checkpoint.bin");
      if (opt.max_minutes > 0) {
        // The first cell always makes progress (at least one round); later ones start only
        // while this invocation has time left.
        to.max_minutes = std::max(minutes_left(), 1e-9);
        if (started && minutes_left() <= 0) break;
      }
      started = true;
      if (!opt.quiet)
        std::printf("[experiment] %s seed %llu: %s %s\n", model.c_str(), (unsigned long long)seed,
                    to.resume ? "resuming" : "training", to.out_dir.c_str());
      std::fflush(stdout);
      const TrainSummary s = train(cfg, to);
      if (s.env_steps >= cfg.total_steps) {
        evaluate_cell(opt, cfg, to.out_dir);
      } else if (!opt.quiet) {
        std::printf(
            "[experiment] %s seed %llu stopped at its time limit (%lld of %lld steps): "
            "not evaluated; run the same command to continue it\n",
            model.c_str(), (unsigned long long)seed, (long long)s.env_steps,
            (long long)cfg.total_steps);
      }
    }
  evaluate_baselines(opt);
  ExperimentResult res;
  res.opt = opt;
  res.runs = collect_cells(opt.out_dir);
  return write_summary(std::move(res), pictures);
}

ExperimentResult summarize_experiment(const ExperimentOptions& opt, const PictureMaker& pictures) {
  ExperimentResult res;
  res.opt = opt;
  res.runs = collect_cells(opt.out_dir);
  if (res.runs.empty())
    throw std::runtime_error("experiment --summary-only: no cells under '" + opt.out_dir +
                             "' (expected <model>/seed<k>/config.toml)");
  res.opt.base = read_run_config(res.runs.front().dir);
  res.opt.base.threads = opt.base.threads;
  return write_summary(std::move(res), pictures);
}

std::string model_command(const std::vector<CellRun>& cells, const std::string& model,
                          const std::string& out) {
  const CellRun* first = nullptr;
  std::string seeds;
  bool robust = false;
  for (const auto& c : cells) {
    if (c.model != model) continue;
    if (!first) first = &c;
    if (!seeds.empty()) seeds += ',';
    seeds += std::to_string(c.seed);
    robust |= !c.robust.morphs.empty();
  }
  if (!first) throw std::invalid_argument("experiment: no cell of model '" + model + "'");
  const Td3Config cfg = read_run_config(first->dir);
  const std::string flags = config_flags(cfg, {"task", "model", "seed", "steps", "critic"});
  std::string cmd = "anymorph experiment";
  if (cfg.morphs.empty()) cmd += " --task " + cfg.task;
  cmd += " --models " + model + " --seeds " + seeds + " --steps " + std::to_string(cfg.total_steps);
  if (model == "anymorph" && !cfg.critic.empty()) cmd += " --critic " + cfg.critic;
  if (!flags.empty()) cmd += " " + flags;
  return cmd + (robust ? "" : " --no-robustness") + " --out " + out;
}

namespace {

// The cells of one model, in the order of r.runs.
std::vector<const CellRun*> cells_of(const ExperimentResult& r, const std::string& model) {
  std::vector<const CellRun*> v;
  for (const auto& c : r.runs)
    if (c.model == model) v.push_back(&c);
  return v;
}

std::string returns_section(const ExperimentResult& r, const std::vector<std::string>& models) {
  std::string md =
      "## Returns\n\n| policy | finished seeds | env steps | wall time per seed (h) | training "
      "return | zero-shot return |\n|---|---|---|---|---|---|\n";
  for (const auto& model : models) {
    std::vector<double> tr, te, wall;
    int64_t steps = 0;
    int finished = 0;
    for (const auto* c : cells_of(r, model)) {
      if (!c->finished) continue;
      ++finished;
      steps = std::max(steps, c->env_steps);
      wall.push_back(c->wall_s / 3600);
      if (c->train.present) tr.push_back(c->train.overall);
      if (c->test.present) te.push_back(c->test.overall);
    }
    char w[32];
    std::snprintf(w, sizeof w, "%.2f", wall.empty() ? 0.0 : mean_ci95(wall).mean);
    md += "| " + model + " | " + std::to_string(finished) + " | " + std::to_string(steps) + " | " +
          (wall.empty() ? "-" : w) + " | " + format_mean_ci(mean_ci95(tr)) + " | " +
          format_mean_ci(mean_ci95(te)) + " |\n";
  }
  const Baselines& b = r.baselines;
  md += "| random | | | | " + format_mean_ci(b.train_random.episodes) + " | " +
        format_mean_ci(b.test_random.episodes) + " |\n";
  md += "| zero | | | | " + format_mean_ci(b.train_zero.episodes) + " | " +
        format_mean_ci(b.test_zero.episodes) + " |\n";
  return md;
}

std::string zero_shot_section(const ExperimentResult& r, const std::vector<std::string>& models) {
  const Baselines& b = r.baselines;
  if (!b.test_zero.present) return "";
  std::string md = "\n## Zero-shot return per held-out morphology\n\n| morphology |";
  for (const auto& m : models) md += " " + m + " |";
  md += " random | zero |\n|---|";
  for (std::size_t i = 0; i < models.size() + 2; ++i) md += "---|";
  md += "\n";
  for (std::size_t k = 0; k < b.test_zero.morphs.size(); ++k) {
    const std::string& name = b.test_zero.morphs[k];
    md += "| " + name + " |";
    for (const auto& model : models) {
      std::vector<double> v;
      for (const auto* c : cells_of(r, model))
        for (std::size_t i = 0; c->finished && i < c->test.morphs.size(); ++i)
          if (c->test.morphs[i] == name) v.push_back(c->test.morph_means[i]);
      md += ' ';
      md += format_mean_ci(mean_ci95(v));
      md += " |";
    }
    char buf[64];
    std::snprintf(buf, sizeof buf, " %.1f | %.1f |\n", b.test_random.morph_means.at(k),
                  b.test_zero.morph_means.at(k));
    md += buf;
  }
  return md;
}

std::string robustness_section(const ExperimentResult& r, const std::vector<std::string>& models) {
  bool any_robust = false;
  for (const auto& c : r.runs) any_robust |= c.finished && !c.robust.morphs.empty();
  if (!any_robust) return "";
  std::string md =
      "\n## Robustness to sensor corruption (training morphologies)\n\nArea under return "
      "against the corrupted fraction c (the most attended sensors first for AnyMorph, a "
      "random order for the baselines), one episode per morphology per seed; mean over "
      "morphologies, CI over seeds.\n\n| model | order | AUC |\n|---|---|---|\n";
  for (const auto& model : models) {
    std::vector<double> per_seed;
    std::string order;
    for (const auto* c : cells_of(r, model)) {
      if (!c->finished || c->robust.morphs.empty()) continue;
      per_seed.push_back(c->robust.auc.mean);
      order = c->robust.order_by;
    }
    md += "| " + model + " | " + order + " | " + format_mean_ci(mean_ci95(per_seed)) + " |\n";
  }
  return md;
}

// A cell's mean return over a split's bodies, one decimal, or "-" where it was not evaluated.
std::string overall_or_dash(const EvalSummary& e) {
  char b[32];
  std::snprintf(b, sizeof b, "%.1f", e.overall);
  return e.present ? std::string(b) : std::string("-");
}

// Cells trained with --validation: the last actor beside the one kept at its best validation
// return (early stopping), which is chosen without the held-out bodies.
std::string validation_section(const ExperimentResult& r, const std::vector<std::string>& models) {
  bool any = false;
  for (const auto& c : r.runs) any |= c.finished && c.best_validation.present;
  if (!any) return "";
  std::string validation_bodies;
  for (const auto& n : r.opt.base.validation)
    validation_bodies += (validation_bodies.empty() ? "" : ", ") + n;
  std::string md =
      "\n## Early stopping on the validation bodies\n\nValidation bodies (held out of training, "
      "not of the benchmark's held-out split): " +
      validation_bodies +
      ". Each cell's last actor beside the actor it kept at its best validation return; model "
      "rows: "
      "mean and 95% CI over finished seeds.\n\n| model | seed | best at step | validation, last | "
      "validation, best | training, last | training, best | zero-shot, last | zero-shot, best "
      "|\n|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& model : models) {
    std::vector<double> cols[6];
    for (const auto* c : cells_of(r, model)) {
      if (!c->finished || !c->best_validation.present) continue;
      const EvalSummary* e[6] = {&c->validation, &c->best_validation, &c->train, &c->best_train,
                                 &c->test,       &c->best_test};
      md += "| " + model + " | " + std::to_string(c->seed) + " | " +
            std::to_string(c->best_val_step) + " |";
      for (int i = 0; i < 6; ++i) {
        // Appended piecewise: GCC 12 warns falsely (-Wrestrict) on " " + std::string.
        md += ' ';
        md += overall_or_dash(*e[i]);
        md += " |";
        if (e[i]->present) cols[i].push_back(e[i]->overall);
      }
      md += "\n";
    }
    if (cols[1].empty()) continue;
    md += "| " + model + " | mean | |";
    for (const auto& col : cols) {
      md += ' ';
      md += format_mean_ci(mean_ci95(col));
      md += " |";
    }
    md += "\n";
  }
  return md;
}

std::string cells_section(const ExperimentResult& r, const std::vector<std::string>& models) {
  const ExperimentOptions& o = r.opt;
  std::string md =
      "\n## Cells\n\n| model | seed | env steps | wall time (h) | state | training return | "
      "zero-shot return |\n|---|---|---|---|---|---|---|\n";
  for (const auto& c : r.runs) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "| %s | %llu | %lld / %lld | %.2f | %s | ", c.model.c_str(),
                  (unsigned long long)c.seed, (long long)c.env_steps, (long long)c.total_steps,
                  c.wall_s / 3600, c.finished ? "finished" : "in progress");
    md += buf;
    md += overall_or_dash(c.train) + " | " + overall_or_dash(c.test) + " |\n";
  }
  md +=
      "\nEach model's cells, with the flags they were trained with (the same command continues "
      "a stopped cell):\n\n```sh\n";
  for (const auto& m : models) md += model_command(r.runs, m, o.out_dir) + "\n";
  return md + "```\n";
}

}  // namespace

std::string summary_markdown(const ExperimentResult& r) {
  const ExperimentOptions& o = r.opt;
  const std::string task = o.base.morphs.empty() ? o.base.task : "custom bodies";
  std::vector<std::string> models;  // every model with a cell, in known_models() order
  for (const auto& c : r.runs)
    if (std::find(models.begin(), models.end(), c.model) == models.end()) models.push_back(c.model);
  std::string md = "# Experiment: " + task + "\n\n";
  md += std::to_string(o.base.total_steps) + " environment steps per cell (preset " +
        o.base.preset + ", physics " + o.base.physics + ", observation " + o.base.observation +
        "). Returns are deterministic evaluations, " + std::to_string(o.eval_episodes) +
        " episodes of up to " + std::to_string(kBenchmarkEpisodeSteps) +
        " steps per morphology, averaged over the split's morphologies. Actor rows: mean and 95% "
        "CI (Student's t) over the finished seeds. Random and zero rows: CI over their pooled "
        "episodes. Cells that have not reached their step budget are listed under Cells and left "
        "out of the tables.\n\n";
  md += returns_section(r, models) + zero_shot_section(r, models) + validation_section(r, models) +
        robustness_section(r, models) + cells_section(r, models);
  if (!r.pictures.empty()) {
    md += "\n## Pictures\n\n";
    for (const auto& p : r.pictures) md += "![" + p + "](" + p + ")\n\n";
  }
  return md;
}

}  // namespace anymorph::rl
