#include "figures.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <stdexcept>

#include "draw.h"

namespace anymorph::draw {

namespace fs = std::filesystem;

namespace {
std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}
}  // namespace

void plot_robustness(const rl::RobustnessResult& r, const std::string& title,
                     const std::string& path) {
  LinePlot p;
  p.title = title;
  p.xlabel = "fraction of sensors corrupted (most attended first)";
  p.ylabel = "episode return";
  for (const auto& m : r.morphs) {
    Series s;
    s.label = m.name + "  (AUC " + fmt("%.1f", m.auc_ci.mean) + ")";
    s.x = r.fractions;
    s.y = m.mean;
    s.markers = true;
    p.series.push_back(std::move(s));
  }
  save_line_plot(p, path);
}

void plot_robustness_models(const std::vector<std::string>& models,
                            const std::vector<std::vector<rl::RobustnessResult>>& results,
                            const std::string& title, const std::string& path) {
  LinePlot p;
  p.title = title;
  p.xlabel = "fraction of sensors corrupted (most attended first)";
  p.ylabel = "mean return over morphologies";
  for (std::size_t k = 0; k < models.size(); ++k) {
    const auto& seeds = results.at(k);
    if (seeds.empty()) continue;
    const std::vector<double>& fr = seeds[0].fractions;
    Series s;
    s.x = fr;
    s.markers = true;
    std::vector<double> aucs;
    for (std::size_t f = 0; f < fr.size(); ++f) {
      std::vector<double> v;  // per seed: mean over morphologies
      for (const auto& r : seeds) {
        double m = 0;
        for (const auto& mr : r.morphs) m += mr.mean.at(f) / double(r.morphs.size());
        v.push_back(m);
      }
      const rl::MeanCI ci = rl::mean_ci95(v);
      s.y.push_back(ci.mean);
      s.lo.push_back(ci.mean - ci.half_width);
      s.hi.push_back(ci.mean + ci.half_width);
    }
    if (seeds.size() < 2) s.lo.clear(), s.hi.clear();
    for (const auto& r : seeds) aucs.push_back(r.auc.mean);
    s.label = models[k] + " (" + std::to_string(seeds.size()) + " seed" +
              (seeds.size() > 1 ? "s" : "") + ", AUC " + fmt("%.1f", rl::mean_ci95(aucs).mean) +
              ")";
    p.series.push_back(std::move(s));
  }
  save_line_plot(p, path);
}

void plot_attention(const rl::AttentionMap& a, const std::string& path) {
  HeatMap h;
  h.title = "Max cross-attention over an episode: " + a.morph + " (return " + fmt("%.1f", a.ret) +
            ", " + std::to_string(a.length) + " steps)";
  h.xlabel = "sensor (body:value)";
  h.ylabel = "motor";
  h.value_label = "attention (max over time)";
  h.rows = a.n_a, h.cols = a.n_s;
  h.values = a.max;
  h.row_labels = a.motors;
  h.col_labels = a.sensors;
  h.vmin = 0;
  h.col_group = 19;  // one block per body (docs/benchmark.md, Observations)
  h.vmax = std::max(1e-6, *std::max_element(a.max.begin(), a.max.end()));
  // Cells at least 9 px wide so that every sensor name stays legible; rows a little taller.
  const int width = std::max(900, 200 + 9 * a.n_s + 150);
  const int height = 46 + std::max(24 * a.n_a, 200) + 150;
  save_heat_map(h, path, width, height);
}

void plot_training_curves(const std::vector<rl::TrainingCurve>& curves, const std::string& title,
                          const std::string& path) {
  LinePlot p;
  p.title = title;
  p.xlabel = "environment steps (all training morphologies)";
  p.ylabel = "mean return over training morphologies";
  p.x_from_zero = true;
  for (const auto& c : curves) {
    Series s;
    s.label =
        c.label + " (" + std::to_string(c.seeds) + " seed" + (c.seeds > 1 ? "s, 95% CI" : "") + ")";
    s.x = c.steps;
    s.y = c.mean;
    s.lo = c.lo;
    s.hi = c.hi;
    p.series.push_back(std::move(s));
  }
  save_line_plot(p, path);
}

void plot_zero_shot(const rl::ZeroShot& z, const std::string& title, const std::string& path) {
  BarChart c;
  c.title = title;
  c.ylabel = "return (mean, 95% CI)";
  c.categories = z.morphs;
  c.categories.push_back("mean");
  for (std::size_t g = 0; g < z.labels.size(); ++g) {
    BarSeries s;
    s.label = z.labels[g];
    for (const auto& m : z.cells[g]) s.value.push_back(m.mean), s.error.push_back(m.half_width);
    s.value.push_back(z.overall[g].mean);
    s.error.push_back(z.overall[g].half_width);
    c.series.push_back(std::move(s));
  }
  save_bar_chart(c, path, std::max(760, 140 + 110 * int(c.categories.size())), 560);
}

std::vector<std::string> plot_runs(const std::vector<std::string>& runs, const std::string& out_dir,
                                   int episodes, int threads, std::vector<std::string>* notes,
                                   const std::string& physics) {
  const std::vector<rl::RunGroup> groups = rl::group_runs(runs);
  fs::create_directories(out_dir);
  std::vector<rl::TrainingCurve> curves;
  for (const auto& g : groups) curves.push_back(rl::training_curve(g));
  const std::string task = groups[0].cfg.morphs.empty() ? groups[0].cfg.task : "custom bodies";
  std::vector<std::string> out;
  out.push_back(out_dir + "/training_curves.png");
  plot_training_curves(curves, "Training: " + task, out.back());
  try {
    const rl::ZeroShot z = rl::zero_shot(groups, "test", episodes, threads, physics);
    out.push_back(out_dir + "/zero_shot.png");
    plot_zero_shot(z, "Zero-shot return on held-out morphologies: " + task, out.back());
  } catch (const std::invalid_argument& e) {
    // split_morphologies' error: this task (or --morphs run) has no held-out bodies.
    if (notes) notes->push_back(std::string("no zero-shot bars: ") + e.what());
  }
  return out;
}

std::vector<std::string> plot_results(const std::vector<rl::TaskCells>& tasks,
                                      const std::string& out_dir) {
  fs::create_directories(out_dir);
  std::vector<std::string> out;
  for (const bool test : {false, true}) {
    BarChart c;
    c.title = test ? "Zero-shot return on held-out bodies" : "Training return";
    c.ylabel = "return (bars: mean over seeds; dots: seeds)";
    std::vector<const rl::TaskCells*> shown;
    for (const auto& t : tasks)
      if (!test || t.baselines.test_zero.present) shown.push_back(&t);
    if (shown.empty()) continue;
    for (const auto* t : shown) c.categories.push_back(t->task);
    for (const auto& m : rl::known_models()) {
      BarSeries s;
      s.label = m;
      for (const auto* t : shown) {
        std::vector<double> seeds;
        for (const auto& cell : t->cells) {
          const rl::EvalSummary& e = test ? cell.test : cell.train;
          if (cell.model == m && cell.finished && e.present) seeds.push_back(e.overall);
        }
        s.value.push_back(seeds.empty() ? NAN : rl::mean_ci95(seeds).mean);
        s.points.push_back(seeds);
      }
      c.series.push_back(std::move(s));
    }
    for (const bool zero : {false, true}) {
      BarSeries s;
      s.label = zero ? "zero" : "random";
      for (const auto* t : shown) {
        const rl::Baselines& b = t->baselines;
        const rl::EvalSummary& e =
            test ? (zero ? b.test_zero : b.test_random) : (zero ? b.train_zero : b.train_random);
        s.value.push_back(e.present ? e.episodes.mean : NAN);
        s.error.push_back(e.present ? e.episodes.half_width : 0);
      }
      c.series.push_back(std::move(s));
    }
    out.push_back(out_dir + (test ? "/zero_shot_return.png" : "/training_return.png"));
    save_bar_chart(c, out.back(), std::max(760, 160 + 170 * int(c.categories.size())), 560);
  }
  return out;
}

}  // namespace anymorph::draw
