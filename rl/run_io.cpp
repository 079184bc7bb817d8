#include "rl/run_io.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <type_traits>

#include "morphologies/library.h"
#include "policy/io/safetensors.h"
#include "rl/checkpoint.h"

namespace anymorph::rl {

namespace fs = std::filesystem;

MorphSpec spec_of(const sim::Env& env, const morph::Morphology& m) {
  MorphSpec s;
  s.name = env.name();
  s.obs_ids.assign(env.obs_tokens().begin(), env.obs_tokens().end());
  s.act_ids.assign(env.act_tokens().begin(), env.act_tokens().end());
  const morph::LimbView v = morph::limb_view(m);
  s.parent = v.parent;
  s.motor_body = v.motor_body;
  // The simulator and the library agree on the action order: motor j drives body motor_body[j]
  // (q index = body + 2 for non-root bodies, sim/model.h).
  const sim::Model& md = env.model();
  bool same = md.nbody == int(s.parent.size()) && md.nu == int(s.motor_body.size());
  for (int j = 0; same && j < md.nu; ++j) same = md.motor_dof[j] == s.motor_body[j] + 2;
  if (!same)
    throw std::logic_error("spec_of: the limb view of " + m.name +
                           " does not match its simulation model");
  return s;
}

namespace {

std::string quote(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

template <class T>
std::string value_text(const T& v) {
  if constexpr (std::is_same_v<T, std::string>) {
    return quote(v);
  } else if constexpr (std::is_same_v<T, std::vector<std::string>>) {
    std::string out = "[";
    for (std::size_t i = 0; i < v.size(); ++i) out += (i ? ", " : "") + quote(v[i]);
    return out + "]";
  } else if constexpr (std::is_same_v<T, bool>) {
    return v ? "true" : "false";
  } else if constexpr (std::is_floating_point_v<T>) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    return buf;
  } else {
    return std::to_string(v);
  }
}

// Reads one quoted string starting at s[i] == '"'; advances i past it.
std::string read_quoted(const std::string& s, std::size_t& i, const std::string& where) {
  if (i >= s.size() || s[i] != '"') throw std::runtime_error(where + ": expected a quoted string");
  std::string out;
  for (++i; i < s.size() && s[i] != '"'; ++i) {
    if (s[i] == '\\' && i + 1 < s.size()) ++i;
    out += s[i];
  }
  if (i >= s.size()) throw std::runtime_error(where + ": unterminated string");
  ++i;
  return out;
}

template <class T>
void parse_value(const std::string& text, T& out, const std::string& where) {
  std::size_t i = 0;
  if constexpr (std::is_same_v<T, std::string>) {
    out = read_quoted(text, i, where);
  } else if constexpr (std::is_same_v<T, std::vector<std::string>>) {
    out.clear();
    if (text.empty() || text[0] != '[') throw std::runtime_error(where + ": expected a list [...]");
    i = 1;
    while (true) {
      while (i < text.size() && (text[i] == ' ' || text[i] == ',')) ++i;
      if (i < text.size() && text[i] == ']') break;
      out.push_back(read_quoted(text, i, where));
    }
  } else if constexpr (std::is_same_v<T, bool>) {
    if (text == "true")
      out = true;
    else if (text == "false")
      out = false;
    else
      throw std::runtime_error(where + ": expected true or false, got '" + text + "'");
  } else {
    std::istringstream is(text);
    T v{};
    if (!(is >> v) || !is.eof()) throw std::runtime_error(where + ": cannot parse '" + text + "'");
    if constexpr (std::is_floating_point_v<T>)
      if (!std::isfinite(v)) throw std::runtime_error(where + ": value must be finite");
    out = v;
  }
}

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t\r") - b + 1);
}

}  // namespace

std::string config_to_toml(const Td3Config& cfg) {
  std::string out = "# anymorph training configuration\n";
  visit_fields(cfg, [&](const char* name, const auto& v, const char* help) {
    out += std::string("# ") + help + "\n" + name + " = " + value_text(v) + "\n";
  });
  return out;
}

std::string config_to_json(const Td3Config& cfg) {
  std::string out = "{";
  bool first = true;
  visit_fields(cfg, [&](const char* name, const auto& v, const char*) {
    out += std::string(first ? "\n  " : ",\n  ") + quote(name) + ": " + value_text(v);
    first = false;
  });
  return out + "\n}\n";
}

std::string config_flags(const Td3Config& cfg, const std::vector<std::string>& skip) {
  const Td3Config defaults;
  std::vector<std::string> mine, theirs;
  visit_fields(cfg,
               [&](const char*, const auto& v, const char*) { mine.push_back(value_text(v)); });
  visit_fields(defaults,
               [&](const char*, const auto& v, const char*) { theirs.push_back(value_text(v)); });
  std::string out;
  std::size_t i = 0;
  visit_fields(cfg, [&](const char* name, const auto& v, const char*) {
    const std::size_t k = i++;
    if (mine[k] == theirs[k] || std::find(skip.begin(), skip.end(), name) != skip.end()) return;
    std::string flag = std::string("--") + name;
    std::replace(flag.begin(), flag.end(), '_', '-');
    using T = std::decay_t<decltype(v)>;
    std::string text;
    if constexpr (std::is_same_v<T, std::vector<std::string>>) {
      for (const auto& x : v) text += (text.empty() ? "" : ",") + x;
    } else if constexpr (std::is_same_v<T, std::string>) {
      text = v.empty() ? "''" : v;
    } else {
      text = value_text(v);
    }
    out += (out.empty() ? "" : " ") + flag + " " + text;
  });
  return out;
}

Td3Config record_defaults() {
  Td3Config c;
  c.observation = "benchmark";
  return c;
}

Td3Config parse_config_toml(const std::string& text, const std::string& source) {
  Td3Config cfg = record_defaults();
  std::istringstream is(text);
  std::string line;
  int lineno = 0;
  while (std::getline(is, line)) {
    ++lineno;
    line = trim(line);
    if (line.empty() || line[0] == '#') continue;
    const auto eq = line.find('=');
    const std::string where = source + ":" + std::to_string(lineno);
    if (eq == std::string::npos) throw std::runtime_error(where + ": expected key = value");
    const std::string key = trim(line.substr(0, eq)), value = trim(line.substr(eq + 1));
    bool found = false;
    visit_fields(cfg, [&](const char* name, auto& v, const char*) {
      if (key == name) {
        parse_value(value, v, where + ": " + key);
        found = true;
      }
    });
    if (!found) throw std::runtime_error(where + ": unknown key '" + key + "'");
  }
  if (cfg.critic == "auto") cfg.critic = cfg.model == "anymorph" ? "amorpheus" : cfg.model;
  return cfg;
}

namespace {
// A weights file given where a run directory belongs is the likely mistake: say so.
void require_run_directory(const std::string& run_dir) {
  if (fs::is_directory(run_dir)) return;
  if (fs::exists(run_dir))
    throw std::runtime_error("run directory " + run_dir +
                             " is a file, not a run directory (eval, act and render take a weights "
                             "file with --weights)");
  throw std::runtime_error("run directory " + run_dir + " does not exist");
}
}  // namespace

Td3Config read_run_config(const std::string& run_dir) {
  require_run_directory(run_dir);
  const std::string path = run_dir + "/config.toml";
  std::ifstream f(path);
  if (!f) throw std::runtime_error(run_dir + " is not a complete run: " + path + " is missing");
  std::stringstream ss;
  ss << f.rdbuf();
  return parse_config_toml(ss.str(), path);
}

sim::Physics choose_physics(const std::string& flag, const std::string& run_dir) {
  sim::Physics p = sim::Physics::bullet;
  if (!flag.empty())
    p = sim::parse_physics(flag);
  else if (!run_dir.empty())
    p = resolve(read_run_config(run_dir)).physics;
  sim::require_physics(p);
  return p;
}

std::string eval_file_name(const std::string& split, const std::string& policy,
                           sim::Physics run_physics, sim::Physics physics) {
  std::string name = "eval_" + split + "_" + policy;
  if (physics != run_physics) name += std::string("_") + sim::physics_name(physics);
  return name + ".json";
}

void write_text_file(const std::string& path, const std::string& text) {
  write_file_atomic(path, text);
}

void save_actor_file(const std::string& path, const policy::Network<float>& actor) {
  const std::string tmp = path + ".tmp";
  policy::save_network(tmp, actor);
  fs::rename(tmp, path);
}

void save_actor(const std::string& run_dir, const policy::Network<float>& actor,
                const std::vector<morph::Morphology>&) {
  save_actor_file(run_dir + "/actor.safetensors", actor);
}

namespace {
std::string actor_path(const std::string& run_dir) {
  require_run_directory(run_dir);
  const std::string path = run_dir + "/actor.safetensors";
  if (!fs::exists(path))
    throw std::runtime_error(run_dir + " is not a complete run: " + path +
                             " is missing (has the run reached its first checkpoint?)");
  return path;
}
}  // namespace

std::unique_ptr<policy::Network<float>> load_actor_weights(const std::string& path) {
  const policy::Kind actor = policy::Kind::Actor;
  return policy::load_network(path, &actor);
}

std::unique_ptr<policy::Network<float>> load_policy(const std::string& run_dir) {
  const std::string path = actor_path(run_dir);
  const policy::Kind actor = policy::Kind::Actor;
  std::unique_ptr<policy::Network<float>> net = policy::load_network(path, &actor);
  if (fs::exists(run_dir + "/config.toml")) {
    const Td3Config cfg = read_run_config(run_dir);
    if (cfg.model != net->family())
      throw std::runtime_error(path + " holds a " + net->family() + " actor, but " + run_dir +
                               "/config.toml names model " + cfg.model);
  }
  return net;
}

policy::Model<float> load_actor(const std::string& run_dir) {
  const std::string path = actor_path(run_dir);
  const auto st = policy::read_safetensors(path);
  if (const auto it = st.metadata.find("model");
      it != st.metadata.end() && it->second != "anymorph")
    throw std::runtime_error(path + " holds a " + it->second +
                             " actor: this needs AnyMorph (its cross-attention); the baselines "
                             "have none");
  const auto [mcfg, kind] = policy::checkpoint_config(st, path);
  if (kind != policy::Kind::Actor) throw std::runtime_error(path + " holds a critic, not an actor");
  policy::Model<float> m(mcfg, kind);
  policy::load_model(st, path, m);
  return m;
}

CsvLog::CsvLog(const std::string& path, const std::vector<MorphSpec>& specs, bool append)
    : path_(path) {
  if (append && fs::exists(path)) return;
  std::ofstream f(path, std::ios::trunc);
  if (!f) throw std::runtime_error("cannot write " + path);
  f << "step";
  for (const auto& s : specs) f << ",return/" << s.name;
  for (const auto& s : specs) f << ",length/" << s.name;
  f << ",mean_return,critic_loss,actor_loss,q_mean,env_steps_per_s,updates_per_s,wall_s\n";
}

void CsvLog::write(const LogRow& r) {
  std::ofstream f(path_, std::ios::app);
  if (!f) throw std::runtime_error("cannot append to " + path_);
  char buf[64];
  auto num = [&](double v) {
    std::snprintf(buf, sizeof buf, "%.6g", v);
    return std::string(buf);
  };
  f << r.step;
  double mean = 0;
  for (double x : r.returns) {
    f << ',' << num(x);
    mean += x / double(r.returns.size());
  }
  for (int l : r.lengths) f << ',' << l;
  f << ',' << num(mean) << ',' << num(r.critic_loss) << ',' << num(r.actor_loss) << ','
    << num(r.q_mean) << ',' << num(r.env_steps_per_s) << ',' << num(r.updates_per_s) << ','
    << num(r.wall_s) << '\n';
}

void truncate_log(const std::string& path, int64_t step) {
  std::ifstream f(path);
  if (!f) return;
  std::string line, out;
  bool header = true;
  while (std::getline(f, line)) {
    if (header || (!line.empty() && std::stoll(line.substr(0, line.find(','))) <= step))
      out += line + "\n";
    header = false;
  }
  f.close();
  write_file_atomic(path, out);
}

int LogTable::column(const std::string& name) const {
  for (std::size_t i = 0; i < header.size(); ++i)
    if (header[i] == name) return int(i);
  return -1;
}

LogTable read_log(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error("cannot read training log " + path);
  LogTable t;
  std::string line;
  if (!std::getline(f, line)) throw std::runtime_error(path + " is empty");
  {
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) t.header.push_back(cell);
  }
  int lineno = 1;
  while (std::getline(f, line)) {
    ++lineno;
    if (line.empty()) continue;
    std::stringstream ss(line);
    std::string cell;
    std::vector<double> row;
    while (std::getline(ss, cell, ',')) row.push_back(std::strtod(cell.c_str(), nullptr));
    if (row.size() != t.header.size())
      throw std::runtime_error(path + ":" + std::to_string(lineno) + ": expected " +
                               std::to_string(t.header.size()) + " columns, found " +
                               std::to_string(row.size()));
    t.rows.push_back(std::move(row));
  }
  return t;
}

std::string short_build_id(const std::string& commit) {
  std::string id = commit.substr(0, std::min<size_t>(7, commit.find(' ')));
  if (commit.find("uncommitted") != std::string::npos) id += "+";
  return id;
}

std::vector<std::string> read_builds(const std::string& path) {
  std::vector<std::string> builds;
  std::ifstream f(path);
  std::string line;
  if (!std::getline(f, line)) return builds;  // the header
  while (std::getline(f, line)) {
    const size_t a = line.find(','), b = line.find(',', a + 1);
    if (a == std::string::npos || b == std::string::npos) continue;
    const std::string id = short_build_id(line.substr(a + 1, b - a - 1));
    if (std::find(builds.begin(), builds.end(), id) == builds.end()) builds.push_back(id);
  }
  return builds;
}

}  // namespace anymorph::rl
