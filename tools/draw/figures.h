// The experiments' pictures: what each plot shows, made from rl/'s results.
#pragma once

#include <string>
#include <vector>

#include "rl/attention_map.h"
#include "rl/plots_data.h"
#include "rl/results_page.h"
#include "rl/robustness.h"

namespace anymorph::draw {

// Return against corruption fraction, one line per morphology (mean over seeds), AUC in the legend.
void plot_robustness(const rl::RobustnessResult& r, const std::string& title,
                     const std::string& path);
// Return against corruption fraction averaged over the morphologies, one line per model with the
// 95% band over seeds: results[model][seed].
void plot_robustness_models(const std::vector<std::string>& models,
                            const std::vector<std::vector<rl::RobustnessResult>>& results,
                            const std::string& title, const std::string& path);
// Motors x sensors heat map of the maximum attention over the episode.
void plot_attention(const rl::AttentionMap& a, const std::string& path);
// Training curves (one per group, 95% band over seeds).
void plot_training_curves(const std::vector<rl::TrainingCurve>& curves, const std::string& title,
                          const std::string& path);
// Zero-shot bars per held-out morphology (and their mean), one colour per group, 95% CI bars.
void plot_zero_shot(const rl::ZeroShot& z, const std::string& title, const std::string& path);

// `anymorph results`: training_return.png and (when a task has held-out bodies)
// zero_shot_return.png in out_dir, one group of bars per task: each model's mean over finished
// seeds with every seed as a dot, and the random and zero policies with their 95% CI. A model
// without finished seeds on a task has no bar there. Returns the files written.
std::vector<std::string> plot_results(const std::vector<rl::TaskCells>& tasks,
                                      const std::string& out_dir);

// `anymorph plot`: training_curves.png and, when the runs' task has held-out bodies,
// zero_shot.png in out_dir. Returns the files written; `notes` gets why a picture was skipped.
std::vector<std::string> plot_runs(const std::vector<std::string>& runs, const std::string& out_dir,
                                   int episodes, int threads, std::vector<std::string>* notes,
                                   const std::string& physics = "");

}  // namespace anymorph::draw
