#include "rl/experiment.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>

#include "policy/models/families.h"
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
  for (std::size_t i = 0; i < opt.seeds.size(); ++i)
    for (std::size_t j = 0; j < i; ++j)
      if (opt.seeds[i] == opt.seeds[j])
        throw std::invalid_argument("experiment: seed " + std::to_string(opt.seeds[i]) +
                                    " is listed twice");
  if (opt.eval_episodes < 1) throw std::invalid_argument("experiment: --episodes must be >= 1");
}

void read_log_summary(SeedRun& s) {
  const LogTable t = read_log(s.dir + "/log.csv");
  const int cr = t.column("mean_return"), cw = t.column("wall_s");
  if (cr < 0 || t.rows.empty()) return;
  const std::size_t n = std::min<std::size_t>(5, t.rows.size());
  s.final_return = 0;
  for (std::size_t i = t.rows.size() - n; i < t.rows.size(); ++i)
    s.final_return += t.rows[i][cr] / double(n);
  if (cw >= 0) s.wall_s = t.rows.back()[cw];
}

std::string pm(const MeanCI& m) {
  char buf[64];
  if (m.n >= 2)
    std::snprintf(buf, sizeof buf, "%.1f ± %.1f", m.mean, m.half_width);
  else
    std::snprintf(buf, sizeof buf, "%.1f", m.mean);
  return buf;
}

std::string fmt_g(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

}  // namespace

ExperimentResult run_experiment(const ExperimentOptions& opt, const PictureMaker& pictures) {
  check_options(opt);
  ExperimentResult res;
  res.opt = opt;
  fs::create_directories(opt.out_dir);
  for (const std::string& model : opt.models)
    for (uint64_t seed : opt.seeds) {
      SeedRun s;
      s.model = model;
      s.seed = seed;
      s.dir = opt.out_dir + "/" + model + "/seed" + std::to_string(seed);
      Td3Config cfg = opt.base;
      cfg.model = model;
      // --critic chooses the AnyMorph actor's critic; the baselines are compared with their own
      // critics, as in the paper (an SMP actor under Amorpheus's critic is not SMP).
      if (model != "anymorph") cfg.critic.clear();
      cfg.seed = seed;
      TrainOptions to;
      to.out_dir = s.dir;
      to.quiet = opt.quiet;
      to.resume = fs::exists(s.dir + "/checkpoint.bin");
      s.resumed = to.resume;
      if (!opt.quiet)
        std::printf("[experiment] %s seed %llu: %s %s\n", model.c_str(), (unsigned long long)seed,
                    to.resume ? "resuming" : "training", s.dir.c_str());
      std::fflush(stdout);
      s.env_steps = train(cfg, to).env_steps;
      read_log_summary(s);

      const std::unique_ptr<policy::Network<float>> actor = load_policy(s.dir);
      try {
        const auto test = split_morphologies(cfg, "test");
        s.has_test = !test.empty();
        if (s.has_test) {
          EvalOptions eo;
          eo.episodes = opt.eval_episodes;
          eo.threads = cfg.threads;
          eo.max_episode_steps = kBenchmarkEpisodeSteps;
          s.zero_shot = evaluate(actor.get(), test, eo);
          s.zero_shot.split = "test";
          write_text_file(s.dir + "/eval_test_actor.json", eval_json(s.zero_shot) + "\n");
        }
      } catch (const std::invalid_argument&) {
        s.has_test = false;  // --morphs runs and tasks without held-out bodies
      }
      RobustnessOptions ro;
      ro.fractions = opt.fractions;
      ro.seeds = {1'000'003 + seed};  // one deterministic episode per morphology per seed
      ro.max_episode_steps = kBenchmarkEpisodeSteps;
      ro.threads = cfg.threads;
      s.robust = robustness(*actor, training_morphologies(cfg), ro);
      s.robust.split = "train";
      write_text_file(s.dir + "/robustness_train.csv", robustness_csv(s.robust));
      write_text_file(s.dir + "/robustness_train.json", robustness_json(s.robust) + "\n");
      res.runs.push_back(std::move(s));
    }
  if (pictures) res.pictures = pictures(res);
  write_text_file(opt.out_dir + "/summary.md", summary_markdown(res));
  return res;
}

std::string summary_markdown(const ExperimentResult& r) {
  const ExperimentOptions& o = r.opt;
  std::string seeds;
  for (uint64_t s : o.seeds) seeds += (seeds.empty() ? "" : ",") + std::to_string(s);
  std::string md =
      "# Experiment: " + (o.base.morphs.empty() ? o.base.task : "custom bodies") + "\n\n";
  md += "Models " +
        [&] {
          std::string m;
          for (const auto& x : o.models) m += (m.empty() ? "" : ", ") + x;
          return m;
        }() +
        "; seeds " + seeds + "; " + std::to_string(o.base.total_steps) +
        " environment steps per seed (preset " + o.base.preset + ", episode limit " +
        std::to_string(o.base.max_episode_steps) + "). Intervals are 95% (Student's t) over " +
        "seeds unless stated; a value without one had a single seed.\n\n";

  auto runs_of = [&](const std::string& model) {
    std::vector<const SeedRun*> v;
    for (const auto& s : r.runs)
      if (s.model == model) v.push_back(&s);
    return v;
  };
  // Training return.
  md +=
      "## Training return\n\nMean return over the training morphologies (one episode each), "
      "averaged over the last (up to 5) logged rounds.\n\n| model | seeds | env steps | return |\n"
      "|---|---|---|---|\n";
  for (const auto& model : o.models) {
    const auto v = runs_of(model);
    std::vector<double> f;
    int64_t steps = 0;
    for (const auto* s : v) f.push_back(s->final_return), steps = std::max(steps, s->env_steps);
    md += "| " + model + " | " + std::to_string(v.size()) + " | " + std::to_string(steps) + " | " +
          pm(mean_ci95(f)) + " |\n";
  }
  // Zero-shot.
  const bool any_test =
      std::any_of(r.runs.begin(), r.runs.end(), [](const auto& s) { return s.has_test; });
  if (any_test) {
    md += "\n## Zero-shot return (held-out morphologies)\n\n" + std::to_string(o.eval_episodes) +
          " deterministic episodes per morphology per seed; per morphology the seeds' mean "
          "returns are averaged, CI over seeds.\n\n| morphology |";
    for (const auto& m : o.models) md += " " + m + " |";
    md += "\n|---|";
    for (std::size_t i = 0; i < o.models.size(); ++i) md += "---|";
    md += "\n";
    std::vector<std::string> names;
    for (const auto& s : r.runs)
      for (const auto& me : s.zero_shot.morphs)
        if (std::find(names.begin(), names.end(), me.name) == names.end()) names.push_back(me.name);
    for (const auto& n : names) {
      md += "| " + n + " |";
      for (const auto& model : o.models) {
        std::vector<double> v;
        for (const auto* s : runs_of(model))
          for (const auto& me : s->zero_shot.morphs)
            if (me.name == n) v.push_back(me.ret.mean);
        md += " " + (v.empty() ? std::string("-") : pm(mean_ci95(v))) + " |";
      }
      md += "\n";
    }
    md += "| **overall** |";
    for (const auto& model : o.models) {
      std::vector<double> v;
      for (const auto* s : runs_of(model)) v.push_back(s->zero_shot.overall.mean);
      md += " **" + pm(mean_ci95(v)) + "** |";
    }
    md += "\n";
  }
  // Robustness.
  md +=
      "\n## Robustness to sensor corruption (training morphologies)\n\nSensors sorted by the "
      "mean last-decoder-layer cross-attention of a clean episode, most attended first; the "
      "first ceil(c N_S) replaced by N(0,1) noise; one deterministic episode per morphology per "
      "seed. Area under return-vs-c over c in [" +
      fmt_g(o.fractions.front()) + ", " + fmt_g(o.fractions.back()) +
      "]; return at c = 0 and at the last c. Amorpheus and SMP have no cross-attention: their "
      "sensors are corrupted in a random order drawn from the episode seed.\n\n"
      "| model | morphology | return c=0 | return c=last | AUC |\n|---|---|---|---|---|\n";
  for (const auto& model : o.models) {
    const auto v = runs_of(model);
    if (v.empty()) continue;
    std::vector<double> overall;
    const std::size_t M = v[0]->robust.morphs.size();
    std::vector<std::vector<double>> auc_by_seed(v.size());
    for (std::size_t m = 0; m < M; ++m) {
      std::vector<double> a, r0, r1;
      for (std::size_t k = 0; k < v.size(); ++k) {
        const auto& mr = v[k]->robust.morphs[m];
        a.push_back(mr.auc_ci.mean);
        r0.push_back(mr.mean.front());
        r1.push_back(mr.mean.back());
        auc_by_seed[k].push_back(mr.auc_ci.mean);
      }
      md += "| " + model + " | " + v[0]->robust.morphs[m].name + " | " + pm(mean_ci95(r0)) + " | " +
            pm(mean_ci95(r1)) + " | " + pm(mean_ci95(a)) + " |\n";
    }
    for (const auto& s : auc_by_seed) {
      double mean = 0;
      for (double x : s) mean += x / double(s.size());
      overall.push_back(mean);
    }
    md +=
        "| " + model + " | **mean over morphologies** | | | **" + pm(mean_ci95(overall)) + "** |\n";
  }
  {
    std::string orders;
    for (const auto& model : o.models)
      if (const auto v = runs_of(model); !v.empty())
        orders += (orders.empty() ? "" : "; ") + model + ": " + v[0]->robust.order_by;
    md += "\nCorruption order per model: " + orders + ".\n";
  }
  // Runs.
  md +=
      "\n## Runs\n\n| model | seed | directory | env steps | wall time (s) | resumed |\n"
      "|---|---|---|---|---|---|\n";
  for (const auto& s : r.runs) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.0f", s.wall_s);
    md += "| " + s.model + " | " + std::to_string(s.seed) + " | `" + s.dir + "` | " +
          std::to_string(s.env_steps) + " | " + buf + " | " + (s.resumed ? "yes" : "no") + " |\n";
  }
  if (!r.pictures.empty()) {
    md += "\n## Pictures\n\n";
    for (const auto& p : r.pictures) md += "![" + p + "](" + p + ")\n\n";
  }
  return md;
}

}  // namespace anymorph::rl
