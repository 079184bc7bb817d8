// MJCF (MuJoCo XML) reading and writing for the planar subset of BENCHMARK.md section 1.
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
