// The benchmark's morphologies: the four embedded family templates, the 32 named variants as
// recipes (docs/benchmark.md, The 32 morphologies), random variants, and name-or-path resolution.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "morphologies/error.h"
#include "morphologies/morphology.h"
#include "morphologies/variants.h"

namespace anymorph::morph {

// The families in token order (tokens.h): cheetah, walker, humanoid, hopper, custom.
const std::vector<std::string>& family_names();
// The template names, one per real family, in family order (cheetah_7_full, walker_7_main,
// humanoid_2d_9_full, hopper_5).
const std::vector<std::string>& template_names();
// The parsed template of a real family (embedded in the library; no file access).
const Morphology& family_template(const std::string& family);
// The embedded MJCF text of a template.
const std::string& template_xml(const std::string& template_name);

struct Recipe {
  std::string name;
  std::string template_name;
  std::vector<Operation> ops;
};
// The 32 benchmark recipes, templates first then in the order of docs/benchmark.md's table.
const std::vector<Recipe>& benchmark_recipes();
// The 32 benchmark names, in benchmark_recipes() order.
std::vector<std::string> benchmark_names();
// Builds a benchmark morphology; unknown names throw morph::Error listing the valid ones.
Morphology make_benchmark(const std::string& name);
// Applies `ops` to the template `template_name` and names the result.
Morphology make_variant(const std::string& template_name, const std::vector<Operation>& ops,
                        const std::string& name);
// A benchmark name, or a path to an MJCF file (anything containing '/' or ending in .xml).
Morphology resolve_morphology(const std::string& name_or_path);

// Sets family, template_index and limb_type from the body names: if the bodies are a subset of
// exactly one template's bodies (and each motor drives a body the template also drives), the
// model belongs to that family; otherwise it is "custom", indexed by pre-order / actuator order.
void identify_family(Morphology& m);

// Loads an MJCF file (morphologies/mjcf.h read_mjcf_file) and infers its family, template indices
// and limb types from the body names (identify_family). Throws morph::Error.
Morphology load_mjcf(const std::string& path);
// The same for MJCF text: `source_name` names it in error messages, `base_dir` resolves includes.
Morphology parse_mjcf(const std::string& xml_text, const std::string& source_name,
                      const std::string& base_dir);

// `count` random valid variants of a family's template (random prunes and splices, then limb
// lengths scaled by U(0.8, 1.2), then lowered/raised so the lowest point matches the template's).
// Each keeps at least one motor, names are "<family>_rand<seed>_<k>", and the same seed gives the
// same variants on every platform (std::mt19937_64 with our own uniform draws).
std::vector<Morphology> random_variants(const std::string& family, int count, uint64_t seed);

// Sets `v.base` for a variant `v` made from `from`: from's own base, or from's name when it is a
// benchmark body, as long as the two have the same bodies; none once the structure changed.
void record_base(Morphology& v, const Morphology& from);

// `count` variants of `m` with its structure kept: every limb's lengths scaled by
// U(1 - spread, 1 + spread) about its joint, then the robot raised or lowered so its lowest point
// matches m's. Names are "<m.name>_len<seed>_<k>"; the same seed gives the same variants. For
// widening a training set without adding a structure the held-out bodies might share.
std::vector<Morphology> length_variants(const Morphology& m, int count, uint64_t seed,
                                        double spread = 0.2);

// The limb view of a robot, what the limb-based baselines (Amorpheus, SMP) read: the bodies in
// pre-order, which is the observation order (19 values per body; docs/benchmark.md,
// Observations), and for each action value, in the simulator's action order (motors stably sorted
// by template index), the body whose hinge it drives.
struct LimbView {
  std::vector<int> parent;      // [N_B] parent body, -1 for the root
  std::vector<int> children;    // [N_B] number of children
  std::vector<int> motor_body;  // [N_A] body driven by each action value
  int max_children() const;     // the largest entry of children (0 for a lone body)
};
// Throws morph::Error naming the motor whose joint is not a non-root body's hinge.
LimbView limb_view(const Morphology& m);
// The most children of any body of any of `ms`: SMP's number of down-message slots.
int max_children(const std::vector<Morphology>& ms);

}  // namespace anymorph::morph
