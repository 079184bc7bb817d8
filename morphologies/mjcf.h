// MJCF (MuJoCo XML) reading and writing for the planar subset the benchmark uses
// (docs/benchmark.md, Families and templates).
//
// Read: <compiler angle coordinate inertiafromgeom>, <option timestep integrator gravity>,
// <default> (nested classes, class= / childclass=) for joint/geom/motor, <include file>, one root
// body with slide x, slide z, hinge y and a tree of bodies with exactly one hinge each, geoms
// capsule/sphere (plane only as the floor), <inertial> when inertiafromgeom is false/auto,
// <motor>, and <custom><text name="anymorph_base" data=NAME> (Morphology::base). Conventions as
// MuJoCo 2.2.2 (angle defaults to degree, coordinate to local), except
// that a missing `limited`/`ctrllimited` means "auto" (limited iff a range is given), as in
// current MuJoCo. With coordinate="global" every position, axis and orientation given (or
// defaulted) is global and converted to the body frame. Unrelated elements are ignored; anything
// in the subset that is malformed or unsupported throws morph::Error "file:line: <elem>: why".
#pragma once

#include <string>

#include "morphologies/error.h"
#include "morphologies/morphology.h"

namespace anymorph::morph {

// Reads MJCF text as written: family "custom", template indices by pre-order / actuator order,
// no limb types. `source_name` names it in error messages, `base_dir` resolves includes. The
// family inference on top of it is library.h's parse_mjcf / load_mjcf (identify_family).
Morphology read_mjcf(const std::string& xml_text, const std::string& source_name,
                     const std::string& base_dir);
// read_mjcf of a file (includes resolved relative to it).
Morphology read_mjcf_file(const std::string& path);

// MJCF text of `m`: local coordinates, radians, every attribute explicit; parse_mjcf reads it
// back to the same description, and MuJoCo loads it.
std::string write_mjcf(const Morphology& m);

}  // namespace anymorph::morph
