// MJCF (MuJoCo XML) reading and writing for the planar subset the benchmark uses
// (docs/benchmark.md, Families and templates).
//
// Read: <compiler angle coordinate inertiafromgeom>, <option timestep integrator gravity>,
// <default> (nested classes, class= / childclass=) for joint/geom/motor, <include file>, one root
// body with slide x, slide z, hinge y and a tree of bodies with exactly one hinge each, geoms
// capsule/sphere (plane only as the floor), <inertial> when inertiafromgeom is false/auto, and
// <motor>. Conventions as MuJoCo 2.2.2 (angle defaults to degree, coordinate to local), except
// that a missing `limited`/`ctrllimited` means "auto" (limited iff a range is given), as in
// current MuJoCo. With coordinate="global" every position, axis and orientation given (or
// defaulted) is global and converted to the body frame. Unrelated elements are ignored; anything
// in the subset that is malformed or unsupported throws morph::Error "file:line: <elem>: why".
#pragma once

#include <string>

#include "morphologies/error.h"
#include "morphologies/morphology.h"

namespace anymorph::morph {

// Loads an MJCF file (includes resolved relative to it). The family, template indices and limb
// types are inferred from the body names (library.h: identify_family). Throws morph::Error.
Morphology load_mjcf(const std::string& path);

// Parses MJCF text. `source_name` names it in error messages, `base_dir` resolves includes.
Morphology parse_mjcf(const std::string& xml_text, const std::string& source_name,
                      const std::string& base_dir);

// MJCF text of `m`: local coordinates, radians, every attribute explicit; parse_mjcf reads it
// back to the same description, and MuJoCo loads it.
std::string write_mjcf(const Morphology& m);

namespace detail {
// parse_mjcf without the family inference (family "custom", indices by pre-order), used to read
// the embedded templates themselves.
Morphology parse_mjcf_untagged(const std::string& xml_text, const std::string& source_name,
                               const std::string& base_dir);
}  // namespace detail

}  // namespace anymorph::morph
