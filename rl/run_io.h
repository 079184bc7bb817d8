// A run directory's files: config (TOML-style key = value, and JSON), the CSV log, the exported
// actor. Shared by train, eval and the experiment commands.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "morphologies/morphology.h"
#include "policy/models/anymorph.h"
#include "policy/models/families.h"
#include "rl/td3.h"
#include "sim/env.h"

namespace anymorph::rl {

// The tokens from the environment, the limb view from the morphology (morph::limb_view); the
// two must describe the same robot (checked: bodies and motors).
MorphSpec spec_of(const sim::Env& env, const morph::Morphology& m);

std::string config_to_toml(const Td3Config& cfg);
std::string config_to_json(const Td3Config& cfg);
// The command-line flags that give `cfg` from the defaults (`--name value` for every field that
// differs, the fields in `skip` left out): how a summary says which command reproduces a run.
std::string config_flags(const Td3Config& cfg, const std::vector<std::string>& skip = {});
// What a config file means by the keys it leaves out: the defaults, except where a default changed
// after the key was added. Files from before then lack the key and had the old value (the
// benchmark observation layout), so that old runs resume and their config.toml reruns them.
Td3Config record_defaults();
// Parses config_to_toml's format, keys left out as record_defaults(); `source` names the file in
// errors (line and key). A critic of "auto" reads as the limb critic for the AnyMorph actor: runs
// record the critic they train, so only files of older builds hold "auto", and there it meant the
// limb critic (the default before SMP's critic).
Td3Config parse_config_toml(const std::string& text, const std::string& source);
// `run_dir`/config.toml; a clear error when the directory or the file is missing.
Td3Config read_run_config(const std::string& run_dir);
// The physics a command runs on: `flag` when given (`--physics`), else the run's own when there is
// a run, else Bullet. Throws when the choice is unknown or not built.
sim::Physics choose_physics(const std::string& flag, const std::string& run_dir);
// The name of a run's evaluation file: eval_<split>_<policy>.json on the physics the run trained
// on, eval_<split>_<policy>_<physics>.json on the other (cross-physics zero-shot).
std::string eval_file_name(const std::string& split, const std::string& policy,
                           sim::Physics run_physics, sim::Physics physics);

void write_text_file(const std::string& path, const std::string& text);  // atomic

// The actor as safetensors with PyTorch names (actor.safetensors), written atomically; the
// metadata names the family and sizes (SMP: max_children too).
void save_actor(const std::string& run_dir, const policy::Network<float>& actor,
                const std::vector<morph::Morphology>& morphs);
// The same format at any path, written atomically.
void save_actor_file(const std::string& path, const policy::Network<float>& actor);
// Loads `run_dir`/actor.safetensors, of any family, into a network of the sizes its metadata
// gives; an error when the run's config names another model than the file.
std::unique_ptr<policy::Network<float>> load_policy(const std::string& run_dir);
// An exported actor file of any family (the metadata names it; none: AnyMorph).
std::unique_ptr<policy::Network<float>> load_actor_weights(const std::string& path);
// The same for an AnyMorph run only (what the attention tools need): a baseline run is an error
// that says so.
policy::Model<float> load_actor(const std::string& run_dir);

struct LogRow {
  int64_t step = 0;
  std::vector<double> returns;  // per training morphology
  std::vector<int> lengths;
  double critic_loss = 0, actor_loss = 0, q_mean = 0;
  double env_steps_per_s = 0, updates_per_s = 0, wall_s = 0;
};

// log.csv: step, return/<morph>..., length/<morph>..., mean_return, losses, Q, rates, wall time.
class CsvLog {
 public:
  CsvLog(const std::string& path, const std::vector<MorphSpec>& specs, bool append);
  void write(const LogRow& row);

 private:
  std::string path_;
};

// Drops rows with step > `step` (rows written after the checkpoint a run resumes from).
void truncate_log(const std::string& path, int64_t step);

struct LogTable {
  std::vector<std::string> header;
  std::vector<std::vector<double>> rows;
  int column(const std::string& name) const;  // -1 if absent
};
LogTable read_log(const std::string& path);

// A commit as core::source_commit() or sessions.csv gives it, shortened as `git log --oneline`
// does, with "+" when the build had uncommitted changes.
std::string short_build_id(const std::string& commit);
// The builds that trained a run, from its sessions.csv (`path`): each commit once, in the order
// they ran, shortened as `git log --oneline` does, "+" marking uncommitted changes. Empty when the
// file is missing (runs from before the record).
std::vector<std::string> read_builds(const std::string& path);

}  // namespace anymorph::rl
