// The sensor-corruption experiment (docs/method.md, Robustness): sort the sensors by the mean over
// a clean episode and over the motors (queries) of the last decoder layer's cross-attention, most
// attended first; corrupt the first ceil(c * N_S) of that order with N(0,1) noise, for each
// fraction c; one deterministic episode per morphology per seed; return against c, and the area
// under that curve (trapezoids over c). The baselines (Amorpheus, SMP) have no cross-attention:
// for them the order is a random permutation of the sensors drawn from the episode seed, so their
// curves measure robustness to corrupting arbitrary sensors (RobustnessResult::order_by says
// which order a result used).
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "morphologies/morphology.h"
#include "policy/models/anymorph.h"
#include "policy/models/network.h"
#include "rl/stats.h"
#include "sim/physics.h"

namespace anymorph::rl {

// Mean over the rows (motors) of an attention matrix [N_A, N_S] -> [N_S].
std::vector<double> sensor_importance(std::span<const double> attn, int n_a, int n_s);
// Sensor indices by decreasing importance; equal values keep index order (deterministic).
std::vector<int> corruption_order(std::span<const double> importance);
// ceil(fraction * n_s), robust to rounding (0.3 * 10 is 3, not 4); fraction in [0, 1].
int corrupted_count(double fraction, int n_s);
// [N_S] mask with the first corrupted_count(fraction) sensors of `order` set. For c0 < c1 the
// mask of c0 is a subset of the mask of c1: the corruption is cumulative.
std::vector<char> corruption_mask(std::span<const int> order, double fraction);
// Trapezoidal area under y(x); x increasing.
double area_under_curve(std::span<const double> x, std::span<const double> y);
// "0,0.1,0.5,1": increasing, within [0, 1]; `what` names the flag in errors.
std::vector<double> parse_fractions(const std::string& text, const std::string& what);
std::vector<double> default_fractions();  // 0, 0.1, ..., 1

struct RobustnessOptions {
  std::vector<double> fractions = default_fractions();
  std::vector<uint64_t> seeds{0};  // one episode per morphology per seed
  int max_episode_steps = 1000;
  int threads = 2;  // episodes of one morphology run in parallel
  sim::Physics physics = sim::Physics::bullet;
};

struct MorphRobustness {
  std::string name;
  int n_s = 0;
  std::vector<std::vector<int>> order;       // [seed][N_S] corruption order of that seed
  std::vector<std::vector<double>> returns;  // [seed][fraction]
  std::vector<double> mean;                  // [fraction] mean over seeds
  std::vector<double> auc;                   // [seed]
  MeanCI auc_ci;                             // over seeds
};

struct RobustnessResult {
  std::string split;
  std::string order_by = "cross-attention";  // or "random" (models without cross-attention)
  std::vector<double> fractions;
  std::vector<uint64_t> seeds;
  std::vector<MorphRobustness> morphs;
  MeanCI auc;  // over morphologies of their mean AUC
};

RobustnessResult robustness(const policy::Network<float>& actor,
                            const std::vector<morph::Morphology>& morphs,
                            const RobustnessOptions& opt);
RobustnessResult robustness(const policy::Model<float>& actor,
                            const std::vector<morph::Morphology>& morphs,
                            const RobustnessOptions& opt);
// A permutation of [0, n) drawn from `seed` (the order for models without cross-attention).
std::vector<int> random_order(int n, uint64_t seed);

// morph, seed, fraction, corrupted, return: one row per episode.
std::string robustness_csv(const RobustnessResult& r);
// Reads robustness_csv's format back (without the corruption orders); errors name file and line.
RobustnessResult read_robustness_csv(const std::string& path);
std::string robustness_json(const RobustnessResult& r);

}  // namespace anymorph::rl
