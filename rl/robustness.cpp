#include "rl/robustness.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <fstream>
#include <map>
#include <numeric>
#include <sstream>
#include <stdexcept>

#include "core/rng.h"
#include "policy/models/families.h"
#include "rl/episode.h"

namespace anymorph::rl {

std::vector<double> sensor_importance(std::span<const double> attn, int n_a, int n_s) {
  if (n_a < 1 || n_s < 1 || attn.size() != std::size_t(n_a) * n_s)
    throw std::invalid_argument("sensor_importance: attention of size " +
                                std::to_string(attn.size()) + " is not " + std::to_string(n_a) +
                                " x " + std::to_string(n_s));
  std::vector<double> imp(n_s, 0.0);
  for (int a = 0; a < n_a; ++a)
    for (int s = 0; s < n_s; ++s) imp[s] += attn[std::size_t(a) * n_s + s] / n_a;
  return imp;
}

std::vector<int> corruption_order(std::span<const double> importance) {
  std::vector<int> order(importance.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return importance[a] > importance[b]; });
  return order;
}

int corrupted_count(double fraction, int n_s) {
  if (!(fraction >= 0 && fraction <= 1))
    throw std::invalid_argument("corruption fraction " + std::to_string(fraction) +
                                " is outside [0, 1]");
  // 1e-9 absorbs the rounding of decimal fractions (0.3 * 10 = 3.0000000000000004).
  return std::clamp(int(std::ceil(fraction * n_s - 1e-9)), 0, n_s);
}

std::vector<char> corruption_mask(std::span<const int> order, double fraction) {
  const int n = int(order.size());
  std::vector<char> mask(n, 0);
  const int k = corrupted_count(fraction, n);
  for (int i = 0; i < k; ++i) mask.at(order[i]) = 1;
  return mask;
}

double area_under_curve(std::span<const double> x, std::span<const double> y) {
  if (x.size() != y.size()) throw std::invalid_argument("area_under_curve: x and y differ in size");
  double a = 0;
  for (std::size_t i = 1; i < x.size(); ++i) a += (x[i] - x[i - 1]) * (y[i] + y[i - 1]) / 2;
  return a;
}

std::vector<double> default_fractions() {
  std::vector<double> f;
  for (int i = 0; i <= 10; ++i) f.push_back(i / 10.0);
  return f;
}

std::vector<double> parse_fractions(const std::string& text, const std::string& what) {
  std::vector<double> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::size_t used = 0;
    double v = 0;
    try {
      v = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != item.size() || !(v >= 0 && v <= 1))
      throw std::invalid_argument(what + ": '" + item + "' is not a fraction in [0, 1]");
    if (!out.empty() && v <= out.back())
      throw std::invalid_argument(what + ": fractions must increase ('" + item + "' after " +
                                  std::to_string(out.back()) + ")");
    out.push_back(v);
  }
  if (out.empty()) throw std::invalid_argument(what + ": no fractions given");
  return out;
}

std::vector<int> random_order(int n, uint64_t seed) {
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  core::Rng rng(seed ^ 0x5DEECE66Dull);
  for (int i = n - 1; i > 0; --i) {  // Fisher-Yates with our own draws: the same on every platform
    const int j = std::min(i, int(rng.uniform(0.0, double(i + 1))));
    std::swap(order[i], order[j]);
  }
  return order;
}

RobustnessResult robustness(const policy::Model<float>& actor,
                            const std::vector<morph::Morphology>& morphs,
                            const RobustnessOptions& opt) {
  return robustness(policy::AnyMorphNetwork<float>(actor), morphs, opt);
}

RobustnessResult robustness(const policy::Network<float>& actor,
                            const std::vector<morph::Morphology>& morphs,
                            const RobustnessOptions& opt) {
  if (opt.fractions.empty() || opt.seeds.empty())
    throw std::invalid_argument("robustness: need at least one fraction and one seed");
  if (opt.fractions.front() != 0.0)
    throw std::invalid_argument(
        "robustness: the fractions must start at 0 (the clean episode "
        "that gives the attention order)");
  const bool by_attention = actor.has_cross_attention();
  RobustnessResult r;
  r.order_by = by_attention ? "cross-attention" : "random";
  r.fractions = opt.fractions;
  r.seeds = opt.seeds;
  const int F = int(opt.fractions.size());
  for (std::size_t mi = 0; mi < morphs.size(); ++mi) {
    MorphRobustness mr;
    mr.name = morphs[mi].name;
    for (uint64_t seed : opt.seeds) {
      // The clean episode (c = 0) both scores c = 0 and gives this seed's sensor order.
      EpisodeOptions eo;
      eo.seed = seed;
      eo.max_steps = opt.max_episode_steps;
      eo.physics = opt.physics;
      eo.attention = by_attention;
      const EpisodeTrace clean = run_episode(actor, morphs[mi], eo);
      mr.n_s = clean.n_s;
      const std::vector<int> order =
          by_attention ? corruption_order(sensor_importance(clean.attn_mean, clean.n_a, clean.n_s))
                       : random_order(clean.n_s, seed * 1'000'003 + mi);
      std::vector<double> rets(F, 0.0);
      rets[0] = clean.ret;
      std::vector<std::exception_ptr> errors(F);
#pragma omp parallel for schedule(dynamic, 1) num_threads(std::max(1, opt.threads))
      for (int f = 1; f < F; ++f) {
        try {
          EpisodeOptions c;
          c.seed = seed;  // the same start as the clean episode: only the corruption differs
          c.max_steps = opt.max_episode_steps;
          c.physics = opt.physics;
          c.corrupt = corruption_mask(order, opt.fractions[f]);
          c.noise_seed = core::kGoldenGamma ^ (seed * 1'000'003 + mi);
          rets[f] = run_episode(actor, morphs[mi], c).ret;
        } catch (...) {
          errors[f] = std::current_exception();  // exceptions may not leave an OpenMP region
        }
      }
      for (const auto& e : errors)
        if (e) std::rethrow_exception(e);
      mr.order.push_back(order);
      mr.auc.push_back(area_under_curve(opt.fractions, rets));
      mr.returns.push_back(std::move(rets));
    }
    mr.mean.assign(F, 0.0);
    for (const auto& rs : mr.returns)
      for (int f = 0; f < F; ++f) mr.mean[f] += rs[f] / double(mr.returns.size());
    mr.auc_ci = mean_ci95(mr.auc);
    r.morphs.push_back(std::move(mr));
  }
  std::vector<double> means;
  for (const auto& m : r.morphs) means.push_back(m.auc_ci.mean);
  r.auc = mean_ci95(means);
  return r;
}

std::string robustness_csv(const RobustnessResult& r) {
  std::string out = "morph,seed,fraction,corrupted,return\n";
  char buf[256];
  for (const auto& m : r.morphs)
    for (std::size_t s = 0; s < r.seeds.size(); ++s)
      for (std::size_t f = 0; f < r.fractions.size(); ++f) {
        std::snprintf(buf, sizeof buf, "%s,%llu,%.6g,%d,%.6g\n", m.name.c_str(),
                      (unsigned long long)r.seeds[s], r.fractions[f],
                      corrupted_count(r.fractions[f], m.n_s), m.returns[s][f]);
        out += buf;
      }
  return out;
}

RobustnessResult read_robustness_csv(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error("cannot read " + path);
  RobustnessResult r;
  std::string line;
  if (!std::getline(f, line) || line != "morph,seed,fraction,corrupted,return")
    throw std::runtime_error(path + ":1: expected the header morph,seed,fraction,corrupted,return");
  int lineno = 1;
  auto index_of = [](auto& v, const auto& x) {
    const auto it = std::find(v.begin(), v.end(), x);
    if (it != v.end()) return std::size_t(it - v.begin());
    v.push_back(x);
    return v.size() - 1;
  };
  std::vector<std::string> names;
  std::vector<std::map<std::pair<std::size_t, std::size_t>, double>> cells;
  while (std::getline(f, line)) {
    ++lineno;
    std::stringstream ss(line);
    std::string name, seed, frac, corrupted, ret;
    std::getline(ss, name, ',');
    std::getline(ss, seed, ',');
    std::getline(ss, frac, ',');
    std::getline(ss, corrupted, ',');
    std::getline(ss, ret);
    try {
      const std::size_t m = index_of(names, name);
      if (cells.size() < names.size()) cells.resize(names.size());
      const std::size_t s = index_of(r.seeds, uint64_t(std::stoull(seed)));
      const std::size_t k = index_of(r.fractions, std::stod(frac));
      cells[m][{s, k}] = std::stod(ret);
    } catch (const std::exception&) {
      throw std::runtime_error(path + ":" + std::to_string(lineno) + ": malformed row '" + line +
                               "'");
    }
  }
  std::vector<double> means;
  for (std::size_t m = 0; m < names.size(); ++m) {
    MorphRobustness mr;
    mr.name = names[m];
    mr.returns.assign(r.seeds.size(), std::vector<double>(r.fractions.size()));
    mr.mean.assign(r.fractions.size(), 0.0);
    for (std::size_t s = 0; s < r.seeds.size(); ++s) {
      for (std::size_t k = 0; k < r.fractions.size(); ++k) {
        const auto it = cells[m].find({s, k});
        if (it == cells[m].end())
          throw std::runtime_error(path + ": " + mr.name + " lacks seed " +
                                   std::to_string(r.seeds[s]) + " at fraction " +
                                   std::to_string(r.fractions[k]));
        mr.returns[s][k] = it->second;
        mr.mean[k] += it->second / double(r.seeds.size());
      }
      mr.auc.push_back(area_under_curve(r.fractions, mr.returns[s]));
    }
    mr.auc_ci = mean_ci95(mr.auc);
    means.push_back(mr.auc_ci.mean);
    r.morphs.push_back(std::move(mr));
  }
  r.auc = mean_ci95(means);
  return r;
}

std::string robustness_json(const RobustnessResult& r) {
  char buf[128];
  auto num_list = [&](const auto& xs) {
    std::string s = "[";
    for (std::size_t i = 0; i < xs.size(); ++i) {
      std::snprintf(buf, sizeof buf, "%s%.6g", i ? "," : "", double(xs[i]));
      s += buf;
    }
    return s + "]";
  };
  std::string out = "{\"split\":\"" + r.split + "\",\"order_by\":\"" + r.order_by +
                    "\",\"fractions\":" + num_list(r.fractions) +
                    ",\"seeds\":" + num_list(r.seeds) + ",\"morphs\":[";
  for (std::size_t i = 0; i < r.morphs.size(); ++i) {
    const auto& m = r.morphs[i];
    // append() rather than chains of operator+ (GCC 12 -O3 warns falsely, -Wrestrict, on those).
    out.append(i ? ",{" : "{").append("\"morph\":\"").append(m.name).append("\",\"sensors\":");
    out.append(std::to_string(m.n_s)).append(",\"mean_return\":").append(num_list(m.mean));
    out.append(",\"returns\":[");
    for (std::size_t s = 0; s < m.returns.size(); ++s)
      out.append(s ? "," : "").append(num_list(m.returns[s]));
    out.append("],\"auc\":").append(num_list(m.auc));
    std::snprintf(buf, sizeof buf, ",\"auc_mean\":%.6g,\"auc_ci95\":%.6g,\"order\":", m.auc_ci.mean,
                  m.auc_ci.half_width);
    out += buf;
    for (std::size_t s = 0; s < m.order.size(); ++s)
      out.append(s ? "," : "[").append(num_list(m.order[s]));
    out += "]}";
  }
  std::snprintf(buf, sizeof buf, "],\"auc_mean\":%.6g,\"auc_ci95\":%.6g}", r.auc.mean,
                r.auc.half_width);
  return out + buf;
}

}  // namespace anymorph::rl
