// Operations that make new morphologies from old ones (docs/benchmark.md, The 32 morphologies).
// Each returns a new description with inertia, indices and motors consistent; errors are
// morph::Error.
#pragma once

#include <string>
#include <vector>

#include "morphologies/error.h"
#include "morphologies/morphology.h"

namespace anymorph::morph {

// Removes `body` and its whole subtree, with their motors.
Morphology prune(const Morphology& m, const std::string& body);

// Removes `body` and attaches its children to its parent so that the first child's joint anchor
// lands on the removed body's joint anchor (the segment is cut out); the root is then lowered by
// the vertical drop between the two anchors, so the spliced chain's foot keeps its height. The
// root's slide-z `ref` is lowered by the same amount, so the z coordinate still reads the height
// offset it read in the source. Needs a body with at least one child (otherwise use prune).
Morphology splice(const Morphology& m, const std::string& body);

// Scales the lengths of `body`'s limb by `factor` (0.1..10) about its joint anchor: capsule
// half-lengths, geom positions and child attachment points; radii stay. Inertia is recomputed.
Morphology scale_limb(const Morphology& m, const std::string& body, double factor);

// Moves the root vertically (and its slide-z `ref` with it) so the lowest geom point is at `z`.
Morphology place_lowest_point(const Morphology& m, double z);

struct Operation {
  enum class Kind { Prune, Splice, Scale };
  Kind kind = Kind::Prune;
  std::string body;
  double factor = 1;  // Scale only
};

// Applies the operations in order.
Morphology apply_operations(const Morphology& m, const std::vector<Operation>& ops);
// "prune bshin, prune fthigh" style text of `ops`.
std::string describe(const std::vector<Operation>& ops);

// Index of the body called `name`; throws morph::Error listing the bodies if absent.
int body_index(const Morphology& m, const std::string& name);

}  // namespace anymorph::morph
