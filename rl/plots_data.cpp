#include "rl/plots_data.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <sstream>
#include <stdexcept>

#include "policy/io/json.h"
#include "rl/evaluate.h"
#include "rl/run_io.h"
#include "rl/trainer.h"

namespace anymorph::rl {

namespace fs = std::filesystem;

namespace {

// Settings that change neither the experiment nor its result's meaning.
bool ignored_in_group(const std::string& key) {
  return key == "seed" || key == "steps" || key == "threads" || key == "checkpoint_every" ||
         key == "save_replay";
}

std::map<std::string, std::string> config_values(const Td3Config& cfg) {
  std::map<std::string, std::string> kv;
  std::stringstream ss(config_to_toml(cfg));
  std::string line;
  while (std::getline(ss, line)) {
    const auto eq = line.find(" = ");
    if (line.empty() || line[0] == '#' || eq == std::string::npos) continue;
    kv[line.substr(0, eq)] = line.substr(eq + 3);
  }
  return kv;
}

double interp(const std::vector<double>& x, const std::vector<double>& y, double at) {
  if (at <= x.front()) return y.front();
  if (at >= x.back()) return y.back();
  const auto it = std::upper_bound(x.begin(), x.end(), at);
  const std::size_t i = std::size_t(it - x.begin());
  const double t = (at - x[i - 1]) / (x[i] - x[i - 1]);
  return y[i - 1] + t * (y[i] - y[i - 1]);
}

struct Curve {
  std::vector<double> steps, ret;
};

Curve read_curve(const std::string& run) {
  const std::string path = run + "/log.csv";
  if (!fs::exists(path))
    throw std::runtime_error(run + " is not a complete run: " + path + " is missing");
  const LogTable t = read_log(path);
  const int cs = t.column("step"), cr = t.column("mean_return");
  if (cs < 0 || cr < 0)
    throw std::runtime_error(path + ": no 'step' and 'mean_return' columns in the header");
  Curve c;
  for (const auto& row : t.rows) {
    if (!c.steps.empty() && row[cs] <= c.steps.back()) continue;  // keep steps increasing
    c.steps.push_back(row[cs]);
    c.ret.push_back(row[cr]);
  }
  if (c.steps.empty()) throw std::runtime_error(path + " has no rows yet (no round finished)");
  return c;
}

}  // namespace

std::vector<RunGroup> group_runs(const std::vector<std::string>& run_dirs) {
  if (run_dirs.empty()) throw std::invalid_argument("no run directories given");
  std::vector<RunGroup> groups;
  std::vector<std::map<std::string, std::string>> keys;  // per group: the grouping settings
  for (const std::string& dir : run_dirs) {
    const Td3Config cfg = read_run_config(dir);
    auto kv = config_values(cfg);
    for (auto it = kv.begin(); it != kv.end();)
      it = ignored_in_group(it->first) ? kv.erase(it) : std::next(it);
    std::size_t g = 0;
    while (g < groups.size() && keys[g] != kv) ++g;
    if (g == groups.size()) {
      groups.push_back({cfg.model, {}, {}, cfg});
      keys.push_back(kv);
    }
    groups[g].runs.push_back(dir);
    groups[g].seeds.push_back(cfg.seed);
  }
  // Labels: the model, then every setting on which the groups differ.
  for (std::size_t g = 0; g < groups.size(); ++g) {
    std::string extra;
    for (const auto& [k, v] : keys[g]) {
      if (k == "model") continue;
      bool differs = false;
      for (const auto& other : keys) differs |= other.at(k) != v;
      if (differs) extra += (extra.empty() ? "" : ", ") + k + "=" + v;
    }
    if (!extra.empty()) groups[g].label += " (" + extra + ")";
  }
  return groups;
}

TrainingCurve training_curve(const RunGroup& g, int points) {
  TrainingCurve tc;
  tc.label = g.label;
  tc.seeds = int(g.runs.size());
  std::vector<Curve> cs;
  for (const auto& r : g.runs) cs.push_back(read_curve(r));
  if (cs.size() == 1) {
    tc.steps = cs[0].steps;
    tc.mean = cs[0].ret;
    return tc;
  }
  // Rounds end at different step counts in different seeds: compare them on one grid.
  double lo = 0, hi = 1e300;
  for (const auto& c : cs) lo = std::max(lo, c.steps.front()), hi = std::min(hi, c.steps.back());
  if (hi < lo) hi = lo;
  const int n = hi > lo ? std::max(2, points) : 1;
  for (int i = 0; i < n; ++i) {
    const double s = n == 1 ? lo : lo + (hi - lo) * i / (n - 1);
    std::vector<double> v;
    for (const auto& c : cs) v.push_back(interp(c.steps, c.ret, s));
    const MeanCI m = mean_ci95(v);
    tc.steps.push_back(s);
    tc.mean.push_back(m.mean);
    tc.lo.push_back(m.mean - m.half_width);
    tc.hi.push_back(m.mean + m.half_width);
  }
  return tc;
}

EvalFile read_eval_json(const std::string& path) {
  // The format is eval_json's own (rl/evaluate.cpp): read exactly that, fail on anything else.
  using policy::Json;
  const Json root = policy::read_json_file(path);
  const Json* morphs = root.find("morphs");
  if (!morphs || morphs->type != Json::Array || morphs->items.empty())
    throw std::runtime_error(path + ": no morphologies in the evaluation");
  EvalFile e;
  for (const Json& m : morphs->items) {
    const Json* name = m.find("morph");
    const Json* returns = m.find("returns");
    if (!name || name->type != Json::String || !returns || returns->type != Json::Array)
      throw std::runtime_error(path + ": malformed evaluation entry " +
                               std::to_string(e.morphs.size()));
    std::vector<double> rets;
    for (const Json& r : returns->items)
      rets.push_back(policy::json_number(r, path, "a return of " + name->str));
    if (rets.empty()) throw std::runtime_error(path + ": " + name->str + " has no returns");
    e.morphs.push_back(name->str);
    e.returns.push_back(std::move(rets));
  }
  return e;
}

ZeroShot zero_shot(const std::vector<RunGroup>& groups, const std::string& split, int episodes,
                   int threads, const std::string& physics) {
  ZeroShot z;
  std::vector<std::map<std::string, std::vector<double>>> pooled(groups.size());
  for (std::size_t g = 0; g < groups.size(); ++g) {
    z.labels.push_back(groups[g].label);
    for (const std::string& run : groups[g].runs) {
      const Td3Config cfg = read_run_config(run);
      const sim::Physics run_physics = resolve(cfg).physics;
      const sim::Physics phys = choose_physics(physics, run);
      const std::string path = run + "/" + eval_file_name(split, "actor", run_physics, phys);
      if (!fs::exists(path)) {
        const std::unique_ptr<policy::Network<float>> actor = load_policy(run);
        EvalOptions opt;
        opt.episodes = episodes;
        opt.threads = threads;
        opt.max_episode_steps = kBenchmarkEpisodeSteps;
        opt.physics = phys;
        EvalResult r = evaluate(actor.get(), split_morphologies(cfg, split), opt);
        r.split = split;
        write_text_file(path, eval_json(r) + "\n");
      }
      const EvalFile e = read_eval_json(path);
      for (std::size_t m = 0; m < e.morphs.size(); ++m) {
        if (std::find(z.morphs.begin(), z.morphs.end(), e.morphs[m]) == z.morphs.end())
          z.morphs.push_back(e.morphs[m]);
        auto& v = pooled[g][e.morphs[m]];
        v.insert(v.end(), e.returns[m].begin(), e.returns[m].end());
      }
    }
  }
  for (std::size_t g = 0; g < groups.size(); ++g) {
    std::vector<MeanCI> row;
    std::vector<double> means;
    for (const auto& m : z.morphs) {
      const auto it = pooled[g].find(m);
      row.push_back(it == pooled[g].end() ? MeanCI{} : mean_ci95(it->second));
      if (it != pooled[g].end()) means.push_back(row.back().mean);
    }
    z.cells.push_back(row);
    z.overall.push_back(mean_ci95(means));
  }
  return z;
}

}  // namespace anymorph::rl
