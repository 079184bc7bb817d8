// The one exception type of morphologies/: every message names where the problem is (file, line,
// element) so a user can fix their MJCF without a debugger.
#pragma once

#include <stdexcept>
#include <string>

namespace anymorph::morph {

struct Error : std::runtime_error {
  using std::runtime_error::runtime_error;
};

}  // namespace anymorph::morph
