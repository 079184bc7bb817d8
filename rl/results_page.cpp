#include "rl/results_page.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "morphologies/tasks.h"
#include "rl/run_io.h"

namespace anymorph::rl {

namespace fs = std::filesystem;

namespace {

std::string fixed(double x, int decimals = 1) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, x);
  return buf;
}

std::string with_commas(int64_t n) {
  std::string s = std::to_string(n), out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (i > 0 && (s.size() - i) % 3 == 0) out += ',';
    out += s[i];
  }
  return out;
}

// Models with a cell in the task, in known_models() order.
std::vector<std::string> models_of(const TaskCells& t) {
  std::vector<std::string> models;
  for (const auto& m : known_models())
    for (const auto& c : t.cells)
      if (c.model == m) {
        models.push_back(m);
        break;
      }
  return models;
}

// The first paragraph of a markdown file, its lines joined by spaces (a table cell holds one
// line); empty when the file is absent.
std::string first_paragraph(const fs::path& file) {
  std::ifstream in(file);
  std::string line, out;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.find_first_not_of(" \t") == std::string::npos) {
      if (out.empty()) continue;
      break;
    }
    if (line.front() == '#' && out.empty()) continue;  // a heading is not the paragraph
    for (char& ch : line)
      if (ch == '|') ch = '/';  // would split the table cell
    if (!out.empty()) out += ' ';
    out += line.substr(line.find_first_not_of(" \t"));
  }
  return out;
}

std::string cell_state(const CellRun& c) {
  if (c.finished) return "finished";
  return "stopped at " + with_commas(c.env_steps) + " of " + with_commas(c.total_steps);
}

}  // namespace

std::vector<TaskCells> collect_tasks(const std::string& root) {
  if (!fs::is_directory(root))
    throw std::runtime_error("results page: '" + root + "' is not a directory");
  std::vector<TaskCells> tasks;
  for (const auto& e : fs::directory_iterator(root)) {
    if (!e.is_directory()) continue;
    TaskCells t;
    t.dir = e.path().string();
    t.task = e.path().filename().string();
    t.cells = collect_cells(t.dir);
    if (t.cells.empty()) continue;
    t.baselines = read_baselines(t.dir);
    t.notes = first_paragraph(e.path() / "notes.md");
    tasks.push_back(std::move(t));
  }
  if (tasks.empty())
    throw std::runtime_error("results page: no experiment cells under '" + root +
                             "' (expected <task>/<model>/seed<k>/config.toml)");
  const std::vector<std::string> order = morph::task_names();
  auto rank = [&](const std::string& n) {
    return std::find(order.begin(), order.end(), n) - order.begin();
  };
  std::sort(tasks.begin(), tasks.end(), [&](const TaskCells& a, const TaskCells& b) {
    return std::pair(rank(a.task), a.task) < std::pair(rank(b.task), b.task);
  });
  return tasks;
}

ModelRow model_row(const TaskCells& t, const std::string& model) {
  ModelRow r;
  r.model = model;
  std::vector<double> tr, te, wall;
  for (const auto& c : t.cells) {
    if (c.model != model) continue;
    ++r.cells;
    r.wall_h_total += c.wall_s / 3600;
    if (!c.finished) continue;
    ++r.finished;
    r.env_steps = std::max(r.env_steps, c.env_steps);
    wall.push_back(c.wall_s / 3600);
    if (c.train.present) tr.push_back(c.train.overall);
    if (c.test.present) te.push_back(c.test.overall);
  }
  r.wall_h_mean = mean_ci95(wall).mean;
  r.train = mean_ci95(tr);
  r.test = mean_ci95(te);
  return r;
}

OrderingCheck ordering_check(const TaskCells& t) {
  OrderingCheck k;
  const ModelRow a = model_row(t, "anymorph");
  const Baselines& b = t.baselines;
  if (a.test.n >= 2 && b.test_random.present && b.test_zero.present) {
    k.zero_shot_known = true;
    const double lower = a.test.mean - a.test.half_width;
    k.zero_shot_above = lower > b.test_random.overall && lower > b.test_zero.overall;
  }
  const ModelRow* best = nullptr;
  ModelRow rows[2] = {model_row(t, "amorpheus"), model_row(t, "smp")};
  for (const auto& r : rows)
    if (r.train.n > 0 && (!best || r.train.mean > best->train.mean)) best = &r;
  if (a.train.n > 0 && best) {
    k.training_known = true;
    k.best_baseline = best->model;
    k.training_gap = a.train.mean - best->train.mean;
    const double base = best->train.mean;
    const bool base_learned = base > 0 &&
                              (!b.train_random.present || base > b.train_random.overall) &&
                              (!b.train_zero.present || base > b.train_zero.overall);
    k.training_gap_percent = base_learned ? 100 * k.training_gap / base : std::nan("");
    const bool overlap =
        a.train.mean + a.train.half_width >= best->train.mean - best->train.half_width;
    k.training_verdict = k.training_gap >= 0 ? "ahead" : overlap ? "level" : "behind";
    k.training_intervals = a.train.n >= 2 && best->train.n >= 2;
  }
  return k;
}

std::string results_page(const std::vector<TaskCells>& tasks, const std::string& title) {
  std::string md = "# " + title + "\n\n";
  const Td3Config first = read_run_config(tasks.front().cells.front().dir);
  md += "Physics " + first.physics + ", preset " + first.preset + ", observation " +
        first.observation +
        " (of the first cell; each row's command gives its own). Returns are deterministic "
        "evaluations, 10 episodes of up to 1,000 steps per body, averaged over the split's "
        "bodies. Model rows: mean and 95% CI (Student's t) over finished seeds; random and zero "
        "rows: CI over their pooled episodes. Cells short of their step budget count towards "
        "the cost only.\n\n";

  // The overview pictures `anymorph results` draws beside the page, when they are there.
  const fs::path root = fs::path(tasks.front().dir).parent_path();
  for (const char* p : {"training_return.png", "zero_shot_return.png"})
    if (fs::exists(root / p)) md += std::string("![") + p + "](" + p + ")\n\n";

  md +=
      "## Returns\n\n| task | policy | finished seeds | env steps | wall time per seed (h) | "
      "training return | zero-shot return |\n|---|---|---|---|---|---|---|\n";
  for (const auto& t : tasks) {
    // The task's own page (per-body returns, cells) when there is one.
    const std::string name = fs::exists(fs::path(t.dir) / "summary.md")
                                 ? "[" + t.task + "](" + t.task + "/summary.md)"
                                 : t.task;
    for (const auto& m : models_of(t)) {
      const ModelRow r = model_row(t, m);
      md += "| " + name + " | " + m + " | " + std::to_string(r.finished) + " of " +
            std::to_string(r.cells) + " | " + (r.finished ? with_commas(r.env_steps) : "-") +
            " | " + (r.finished ? fixed(r.wall_h_mean, 2) : "-") + " | " + format_mean_ci(r.train) +
            " | " + format_mean_ci(r.test) + " |\n";
    }
    const Baselines& b = t.baselines;
    md += "| " + name + " | random | | | | " + format_mean_ci(b.train_random.episodes) + " | " +
          format_mean_ci(b.test_random.episodes) + " |\n";
    md += "| " + name + " | zero | | | | " + format_mean_ci(b.train_zero.episodes) + " | " +
          format_mean_ci(b.test_zero.episodes) + " |\n";
  }

  md +=
      "\n## Every cell\n\nOne row per task x model x seed. A stopped cell continues with its "
      "row's command; only finished cells are evaluated. The build is the commit of the binary "
      "that trained the cell (its sessions.csv; older cells have no record).\n\n"
      "| task | model | seed | state | wall time (h) | training return | zero-shot return | "
      "build |\n|---|---|---|---|---|---|---|---|\n";
  for (const auto& t : tasks)
    for (const auto& m : models_of(t))
      for (const auto& c : t.cells) {
        if (c.model != m) continue;
        auto ret = [&](const EvalSummary& e) {
          return c.finished && e.present ? fixed(e.overall) : std::string("-");
        };
        std::string builds;
        for (const auto& b : c.builds) builds += (builds.empty() ? "" : ", ") + b;
        md += "| " + t.task + " | " + m + " | " + std::to_string(c.seed) + " | " + cell_state(c) +
              " | " + fixed(c.wall_s / 3600, 2) + " | " + ret(c.train) + " | " + ret(c.test) +
              " | " + (builds.empty() ? "not recorded" : builds) + " |\n";
      }

  md +=
      "\n## The paper's ordering\n\nZero-shot: AnyMorph's lower 95% bound over seeds above both "
      "the random and the zero policy's mean (needs two finished seeds). Training: AnyMorph's "
      "mean against the better baseline's: \"ahead\" when it is the higher, \"level\" when it is "
      "lower but the two intervals overlap, \"behind\" otherwise; the gap in percent only where "
      "that baseline scores above the random and the zero policy. The evidence column is the "
      "first paragraph of the task's notes.md.\n\n"
      "| task | zero-shot above random and zero | training return against the better "
      "baseline | evidence |\n|---|---|---|---|\n";
  for (const auto& t : tasks) {
    const OrderingCheck k = ordering_check(t);
    std::string zs;
    if (!t.baselines.test_zero.present)
      zs = "no held-out bodies";
    else if (!k.zero_shot_known)
      zs = "not known (fewer than two finished seeds)";
    else
      zs = k.zero_shot_above ? "yes" : "no";
    std::string tr = "not known (AnyMorph or both baselines unfinished)";
    if (k.training_known) {
      tr = k.training_verdict + ": " + (k.training_gap >= 0 ? "+" : "") + fixed(k.training_gap) +
           " against " + k.best_baseline;
      if (std::isfinite(k.training_gap_percent))
        tr += " (" + std::string(k.training_gap >= 0 ? "+" : "") +
              fixed(k.training_gap_percent, 0) + "%)";
      if (!k.training_intervals) tr += ", one seed on a side: no interval";
    }
    const std::string evidence =
        t.notes.empty() ? "" : t.notes + " ([notes](" + t.task + "/notes.md))";
    md += "| " + t.task + " | " + zs + " | " + tr + " | " + evidence + " |\n";
  }

  double cost = 0;
  int cells = 0, finished = 0;
  for (const auto& t : tasks)
    for (const auto& c : t.cells) {
      cost += c.wall_s / 3600;
      ++cells;
      finished += c.finished;
    }
  md += "\n## Cost\n\n" + std::to_string(cells) + " cells, " + std::to_string(finished) +
        " finished, " + fixed(cost, 1) +
        " hours of training wall time in all (one thread per cell; evaluations not "
        "included).\n";

  md +=
      "\n## Reproduce\n\nEach row's cells, in any directory OUT; the same command continues "
      "cells stopped by `--max-minutes`, and `anymorph results --root OUT` rebuilds this "
      "page.\n\n```sh\n";
  for (const auto& t : tasks)
    for (const auto& m : models_of(t)) md += model_command(t.cells, m, "OUT/" + t.task) + "\n";
  md += "```\n";

  std::string pictures;
  for (const auto& t : tasks)
    for (const char* p : {"training_curves.png", "zero_shot.png"})
      if (fs::exists(fs::path(t.dir) / "plots" / p))
        pictures += "![" + t.task + ": " + p + "](" + t.task + "/plots/" + p + ")\n\n";
  if (!pictures.empty()) md += "\n## Pictures\n\n" + pictures;
  return md;
}

}  // namespace anymorph::rl
