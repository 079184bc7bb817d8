// `anymorph morph ...`: list, inspect, export and generate morphologies.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>

#include "commands.h"
#include "morphologies/geometry.h"
#include "morphologies/library.h"
#include "morphologies/mjcf.h"
#include "morphologies/tasks.h"
#include "morphologies/tokens.h"
#include "sim/rules.h"

namespace anymorph::tools {
namespace {

namespace mo = anymorph::morph;

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

std::string json_str(const std::string& s) {
  std::string o = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') {
      o += '\\';
      o += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", c);
      o += buf;
    } else {
      o += c;
    }
  }
  return o + "\"";
}

std::string json_num(double v) {
  return fmt("%.17g", v);
}

template <size_t N>
std::string json_arr(const std::array<double, N>& v) {
  std::string s = "[";
  for (size_t i = 0; i < N; ++i) {
    if (i) s += ", ";
    s += json_num(v[i]);
  }
  return s + "]";
}

std::string json_ints(const std::vector<int>& v) {
  std::string s = "[";
  for (size_t i = 0; i < v.size(); ++i) {
    if (i) s += ", ";
    s += std::to_string(v[i]);
  }
  return s + "]";
}

// A limit that may be absent (infinite) as JSON: null when there is none.
std::string json_limit(double v) {
  return std::isfinite(v) ? json_num(v) : "null";
}

// The episode's reward and termination rule, which for a generated walker or hopper are derived
// from its stand height and so are worth seeing before training on it.
std::string episode_rules_text(const mo::Morphology& m) {
  sim::Rules r;
  try {
    r = sim::rules_for(m);
  } catch (const std::exception& e) {
    return std::string("episode: no rules (") + e.what() + ")\n";
  }
  std::string s = "episode: reward = forward speed + " + fmt("%g", r.alive_bonus) + " per step - " +
                  fmt("%g", r.ctrl_cost) + " |a|^2, dt " + fmt("%g", r.dt()) + " s, at most " +
                  std::to_string(r.max_steps) + " steps\n";
  std::string ends;
  if (std::isfinite(r.z_lo) || std::isfinite(r.z_hi))
    ends += "root z leaves (" + (std::isfinite(r.z_lo) ? fmt("%.4g", r.z_lo) : "-inf") + ", " +
            (std::isfinite(r.z_hi) ? fmt("%.4g", r.z_hi) : "inf") + ")";
  if (std::isfinite(r.max_abs_angle))
    ends +=
        (ends.empty() ? "" : " or ") + std::string("|root angle| >= ") + fmt("%g", r.max_abs_angle);
  if (r.bounded_state) ends += (ends.empty() ? "" : " or ") + std::string("a state entry >= 100");
  s += "terminates when: " + (ends.empty() ? std::string("never") : ends) +
       "  (limits: " + r.limits_source + ")\n";
  return s;
}

std::string episode_rules_json(const mo::Morphology& m) {
  sim::Rules r;
  try {
    r = sim::rules_for(m);
  } catch (const std::exception& e) {
    return "{\"error\": " + json_str(e.what()) + "}";
  }
  return "{\"dt\": " + json_num(r.dt()) + ", \"max_steps\": " + std::to_string(r.max_steps) +
         ", \"alive_bonus\": " + json_num(r.alive_bonus) +
         ", \"ctrl_cost\": " + json_num(r.ctrl_cost) + ", \"z_lo\": " + json_limit(r.z_lo) +
         ", \"z_hi\": " + json_limit(r.z_hi) +
         ", \"max_abs_angle\": " + json_limit(r.max_abs_angle) +
         ", \"bounded_state\": " + (r.bounded_state ? "true" : "false") +
         ", \"limits_source\": " + json_str(r.limits_source) + "}";
}

void write_file(const std::filesystem::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
  out.close();
  if (!out) throw mo::Error(path.string() + ": cannot write file");
}

std::filesystem::path prepare_dir(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir))
    throw mo::Error(dir + ": cannot create output directory");
  return dir;
}

std::vector<std::string> names_for(const std::string& task) {
  if (task.empty()) return mo::benchmark_names();
  const mo::Task& t = mo::find_task(task);
  std::vector<std::string> all = t.train;
  all.insert(all.end(), t.test.begin(), t.test.end());
  return all;
}

void print_list(const std::string& task) {
  std::vector<std::pair<std::string, std::string>> rows;  // name, split
  if (task.empty()) {
    for (const std::string& n : mo::benchmark_names()) rows.push_back({n, ""});
  } else {
    const mo::Task& t = mo::find_task(task);
    for (const std::string& n : t.train) rows.push_back({n, "train"});
    for (const std::string& n : t.test) rows.push_back({n, "test"});
  }
  std::printf("%-28s %-9s %6s %6s %8s %10s%s\n", "name", "family", "bodies", "motors", "obs",
              "mass_kg", task.empty() ? "" : "  split");
  for (const auto& [name, split] : rows) {
    const mo::Morphology m = mo::make_benchmark(name);
    std::printf("%-28s %-9s %6zu %6zu %8d %10.4f%s%s\n", name.c_str(), m.family.c_str(),
                m.bodies.size(), m.motors.size(), mo::observation_size(m), mo::total_mass(m),
                split.empty() ? "" : "  ", split.c_str());
  }
}

void print_show_text(const mo::Morphology& m) {
  std::printf("%s  (family %s, %zu bodies, %zu motors, observation %d, total mass %.4f kg)\n",
              m.name.c_str(), m.family.c_str(), m.bodies.size(), m.motors.size(),
              mo::observation_size(m), mo::total_mass(m));
  std::printf("source: %s\n", m.source.c_str());
  if (!m.base.empty()) std::printf("length variant of: %s\n", m.base.c_str());
  std::printf("option: timestep %g, integrator %s, dt x4 = %g\n", m.option.timestep,
              m.option.integrator == mo::Integrator::RK4 ? "RK4" : "Euler", 4 * m.option.timestep);
  std::printf("lowest point: %.4f m\n", mo::lowest_point(m));
  std::printf("%s\nbodies (pre-order):\n", episode_rules_text(m).c_str());
  std::vector<int> depth(m.bodies.size(), 0);
  for (size_t i = 0; i < m.bodies.size(); ++i) {
    const mo::Body& b = m.bodies[i];
    if (b.parent >= 0) depth[i] = depth[static_cast<size_t>(b.parent)] + 1;
    std::printf("%*s%-*s mass %8.4f  template #%d  limb type %d\n", 2 * depth[i] + 2, "",
                20 - 2 * depth[i], b.name.c_str(), b.mass, b.template_index, b.limb_type);
    for (const mo::Joint& j : b.joints) {
      const bool hinge = j.type == mo::JointType::Hinge;
      std::printf("%*s  joint %-16s %s", 2 * depth[i] + 2, "", j.name.c_str(),
                  hinge ? "hinge" : "slide");
      if (j.limited)
        std::printf(" range [%.4f, %.4f]%s", j.range_lo, j.range_hi, hinge ? " rad" : " m");
      else
        std::printf(" unlimited");
      std::printf("  stiffness %g damping %g armature %g ref %g\n", j.stiffness, j.damping,
                  j.armature, j.ref);
    }
  }
  std::printf("\nmotors:\n");
  // A robot too large for the custom token range can still be inspected.
  std::vector<int> act, obs;
  std::string no_tokens;
  try {
    act = mo::action_tokens(m);
    obs = mo::observation_tokens(m);
  } catch (const mo::Error& e) {
    no_tokens = e.what();
    act.assign(m.motors.size(), -1);
  }
  for (size_t k = 0; k < m.motors.size(); ++k) {
    const mo::Motor& x = m.motors[k];
    std::printf("  %-18s joint %-18s gear %-6g ctrl [%g, %g]%s  token %d\n",
                x.name.empty() ? "(unnamed)" : x.name.c_str(), x.joint.c_str(), x.gear, x.ctrl_lo,
                x.ctrl_hi, x.ctrllimited ? "" : " (unlimited)", act[k]);
  }
  if (!no_tokens.empty()) {
    std::printf("\nno tokens: %s\n", no_tokens.c_str());
    return;
  }
  std::printf("\nobservation tokens (19 per body):\n");
  for (size_t i = 0; i < m.bodies.size(); ++i)
    std::printf("  %-20s %d..%d\n", m.bodies[i].name.c_str(), obs[i * mo::kObsPerBody],
                obs[i * mo::kObsPerBody + mo::kObsPerBody - 1]);
}

void print_show_json(const mo::Morphology& m) {
  std::ostringstream o;
  o << "{\n  \"name\": " << json_str(m.name) << ",\n  \"family\": " << json_str(m.family)
    << ",\n  \"source\": " << json_str(m.source)
    << ",\n  \"base\": " << (m.base.empty() ? std::string("null") : json_str(m.base))
    << ",\n  \"timestep\": " << json_num(m.option.timestep) << ",\n  \"integrator\": "
    << json_str(m.option.integrator == mo::Integrator::RK4 ? "RK4" : "Euler")
    << ",\n  \"total_mass\": " << json_num(mo::total_mass(m))
    << ",\n  \"episode\": " << episode_rules_json(m)
    << ",\n  \"observation_size\": " << mo::observation_size(m) << ",\n  \"bodies\": [\n";
  for (size_t i = 0; i < m.bodies.size(); ++i) {
    const mo::Body& b = m.bodies[i];
    o << "    {\"name\": " << json_str(b.name) << ", \"parent\": " << b.parent
      << ", \"pos\": " << json_arr(b.pos) << ", \"quat\": " << json_arr(b.quat)
      << ", \"mass\": " << json_num(b.mass) << ", \"com\": " << json_arr(b.com)
      << ", \"inertia\": " << json_arr(b.inertia) << ", \"template_index\": " << b.template_index
      << ", \"limb_type\": " << b.limb_type << ", \"motor\": " << b.motor << ", \"joints\": [";
    for (size_t j = 0; j < b.joints.size(); ++j) {
      const mo::Joint& x = b.joints[j];
      o << (j ? ", " : "") << "{\"name\": " << json_str(x.name)
        << ", \"type\": " << json_str(x.type == mo::JointType::Hinge ? "hinge" : "slide")
        << ", \"pos\": " << json_arr(x.pos) << ", \"axis\": " << json_arr(x.axis)
        << ", \"limited\": " << (x.limited ? "true" : "false") << ", \"range\": ["
        << json_num(x.range_lo) << ", " << json_num(x.range_hi)
        << "], \"stiffness\": " << json_num(x.stiffness) << ", \"damping\": " << json_num(x.damping)
        << ", \"armature\": " << json_num(x.armature) << ", \"ref\": " << json_num(x.ref) << "}";
    }
    o << "], \"geoms\": [";
    for (size_t g = 0; g < b.geoms.size(); ++g) {
      const mo::Geom& x = b.geoms[g];
      o << (g ? ", " : "") << "{\"name\": " << json_str(x.name)
        << ", \"type\": " << json_str(x.type == mo::GeomType::Capsule ? "capsule" : "sphere")
        << ", \"pos\": " << json_arr(x.pos) << ", \"quat\": " << json_arr(x.quat)
        << ", \"radius\": " << json_num(x.radius)
        << ", \"half_length\": " << json_num(x.half_length) << ", \"mass\": " << json_num(x.mass)
        << "}";
    }
    o << "]}" << (i + 1 < m.bodies.size() ? "," : "") << "\n";
  }
  o << "  ],\n  \"motors\": [\n";
  for (size_t k = 0; k < m.motors.size(); ++k) {
    const mo::Motor& x = m.motors[k];
    o << "    {\"name\": " << json_str(x.name) << ", \"joint\": " << json_str(x.joint)
      << ", \"gear\": " << json_num(x.gear)
      << ", \"ctrllimited\": " << (x.ctrllimited ? "true" : "false") << ", \"ctrlrange\": ["
      << json_num(x.ctrl_lo) << ", " << json_num(x.ctrl_hi)
      << "], \"template_index\": " << x.template_index << "}"
      << (k + 1 < m.motors.size() ? "," : "") << "\n";
  }
  o << "  ],\n";
  try {
    const std::string obs = json_ints(mo::observation_tokens(m));
    const std::string act = json_ints(mo::action_tokens(m));
    o << "  \"observation_tokens\": " << obs << ",\n  \"action_tokens\": " << act << "\n}\n";
  } catch (const mo::Error& e) {
    o << "  \"observation_tokens\": null,\n  \"action_tokens\": null,\n  \"tokens_error\": "
      << json_str(e.what()) << "\n}\n";
  }
  std::cout << o.str();
}

struct GenerateArgs {
  std::string base, name, out;
};

// The --prune, --splice and --scale operations in the order they were given.
std::vector<mo::Operation> operations_in_order(const CLI::App& c, const CLI::Option* prune,
                                               const CLI::Option* splice,
                                               const CLI::Option* scale) {
  std::vector<mo::Operation> ops;
  std::map<const CLI::Option*, size_t> used;
  for (const CLI::Option* o : c.parse_order()) {
    if (o != prune && o != splice && o != scale) continue;
    const std::string v = o->results().at(used[o]++);
    if (o == prune) {
      ops.push_back({mo::Operation::Kind::Prune, v, 1});
    } else if (o == splice) {
      ops.push_back({mo::Operation::Kind::Splice, v, 1});
    } else {
      const size_t eq = v.find('=');
      double f = 0;
      try {
        if (eq == std::string::npos) throw std::invalid_argument(v);
        size_t used_chars = 0;
        f = std::stod(v.substr(eq + 1), &used_chars);
        if (used_chars != v.size() - eq - 1) throw std::invalid_argument(v);
      } catch (const std::exception&) {
        throw mo::Error("--scale " + v + ": expected BODY=FACTOR, e.g. --scale thigh=1.2");
      }
      ops.push_back({mo::Operation::Kind::Scale, v.substr(0, eq), f});
    }
  }
  return ops;
}

// `morph generate`: the variant of a->base under ops, written as a->out/a->name.xml.
void write_variant(const GenerateArgs& a, const std::vector<mo::Operation>& ops) {
  if (a.name.empty() || a.name.find_first_of("/\\") != std::string::npos)
    throw mo::Error("--name '" + a.name + "': use a plain name (it becomes the file name)");
  const mo::Morphology base = mo::resolve_morphology(a.base);
  mo::Morphology m = mo::apply_operations(base, ops);
  if (m.motors.empty()) throw mo::Error(a.name + ": the operations leave no motor");
  m.name = a.name;
  m.source = base.name + (ops.empty() ? "" : ": " + mo::describe(ops));
  mo::record_base(m, base);
  const std::filesystem::path path = prepare_dir(a.out) / (a.name + ".xml");
  write_file(path, mo::write_mjcf(m));
  std::printf("wrote %s (%zu bodies, %zu motors; %s)\n", path.string().c_str(), m.bodies.size(),
              m.motors.size(), m.source.c_str());
}

}  // namespace

void add_morph_commands(CLI::App& app) {
  CLI::App* morph = app.add_subcommand(
      "morph", "Robot morphologies: list, show, export, generate, random, lengths");
  morph->require_subcommand(1);

  {
    auto task = std::make_shared<std::string>();
    CLI::App* c = morph->add_subcommand("list", "Table of the 32 benchmark morphologies");
    c->add_option("--task", *task, "Only this task's morphologies, with their train/test split");
    c->callback([task] { print_list(*task); });
  }
  {
    auto target = std::make_shared<std::string>();
    auto json = std::make_shared<bool>(false);
    CLI::App* c =
        morph->add_subcommand("show", "Body tree, joints, motors and tokens of one robot");
    c->add_option("morphology", *target, "Benchmark name or path to an MJCF file")->required();
    c->add_flag("--json", *json, "Machine-readable output");
    c->callback([target, json] {
      const mo::Morphology m = mo::resolve_morphology(*target);
      if (*json)
        print_show_json(m);
      else
        print_show_text(m);
    });
  }
  {
    auto out = std::make_shared<std::string>();
    auto task = std::make_shared<std::string>();
    CLI::App* c = morph->add_subcommand("export", "Write the MJCF of every benchmark variant");
    c->add_option("--out", *out, "Output directory")->required();
    c->add_option("--task", *task, "Only this task's morphologies");
    c->callback([out, task] {
      const std::vector<std::string> names = names_for(*task);
      const std::filesystem::path dir = prepare_dir(*out);
      for (const std::string& n : names)
        write_file(dir / (n + ".xml"), mo::write_mjcf(mo::make_benchmark(n)));
      std::printf("wrote %zu MJCF files to %s\n", names.size(), out->c_str());
    });
  }
  {
    auto a = std::make_shared<GenerateArgs>();
    CLI::App* c = morph->add_subcommand(
        "generate", "Make a variant: operations apply in the order given on the command line");
    c->add_option("--template", a->base, "Starting morphology: benchmark name or MJCF path")
        ->required();
    CLI::Option* pr = c->add_option("--prune", "Remove this body and its subtree (repeatable)")
                          ->type_size(1)
                          ->expected(1)
                          ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
    CLI::Option* sp = c->add_option("--splice", "Remove this body, keep its children (repeatable)")
                          ->type_size(1)
                          ->expected(1)
                          ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
    CLI::Option* sc =
        c->add_option("--scale", "BODY=FACTOR: scale that limb's lengths (repeatable)")
            ->type_size(1)
            ->expected(1)
            ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
    c->add_option("--name", a->name, "Name of the new morphology")->required();
    c->add_option("--out", a->out, "Output directory")->required();
    c->callback([a, c, pr, sp, sc] { write_variant(*a, operations_in_order(*c, pr, sp, sc)); });
  }
  {
    auto family = std::make_shared<std::string>();
    auto count = std::make_shared<int>(10);
    auto seed = std::make_shared<uint64_t>(1);
    auto out = std::make_shared<std::string>();
    CLI::App* c = morph->add_subcommand(
        "random", "Random valid variants of a family (prunes, splices, limb lengths)");
    c->add_option("--family", *family, "cheetah, walker, humanoid or hopper")->required();
    c->add_option("--count", *count, "How many variants")->check(CLI::Range(1, 100000));
    c->add_option("--seed", *seed, "Random seed (same seed, same variants)");
    c->add_option("--out", *out, "Output directory")->required();
    c->callback([family, count, seed, out] {
      const std::vector<mo::Morphology> vs = mo::random_variants(*family, *count, *seed);
      const std::filesystem::path dir = prepare_dir(*out);
      for (const mo::Morphology& m : vs) write_file(dir / (m.name + ".xml"), mo::write_mjcf(m));
      std::printf("wrote %zu variants of %s to %s\n", vs.size(), family->c_str(), out->c_str());
    });
  }
  {
    auto from = std::make_shared<std::vector<std::string>>();
    auto count = std::make_shared<int>(2);
    auto seed = std::make_shared<uint64_t>(1);
    auto spread = std::make_shared<double>(0.2);
    auto out = std::make_shared<std::string>();
    CLI::App* c = morph->add_subcommand(
        "lengths",
        "Variants of given robots with their structure kept and every limb's length "
        "scaled by U(1 - spread, 1 + spread)");
    c->add_option("--from", *from, "morphologies (benchmark names or MJCF paths), comma-separated")
        ->required()
        ->delimiter(',');
    c->add_option("--count", *count, "variants of each")
        ->capture_default_str()
        ->check(CLI::Range(1, 100000));
    c->add_option("--seed", *seed, "random seed (same seed, same variants)")->capture_default_str();
    c->add_option("--spread", *spread, "largest relative change of a limb's length")
        ->capture_default_str()
        ->check(CLI::Range(0.01, 0.89));
    c->add_option("--out", *out, "output directory")->required();
    c->callback([from, count, seed, spread, out] {
      const std::filesystem::path dir = prepare_dir(*out);
      std::size_t n = 0;
      for (const std::string& f : *from)
        for (const mo::Morphology& m :
             mo::length_variants(mo::resolve_morphology(f), *count, *seed, *spread)) {
          write_file(dir / (m.name + ".xml"), mo::write_mjcf(m));
          ++n;
        }
      std::printf("wrote %zu length variants to %s\n", n, out->c_str());
    });
  }
}

}  // namespace anymorph::tools
