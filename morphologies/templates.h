// The family templates' MJCF text, compiled into the library (generated templates.cpp).
#pragma once

#include <string>
#include <vector>

namespace anymorph::morph::detail {

struct EmbeddedTemplate {
  std::string name;  // file stem, e.g. "hopper_5"
  std::string xml;
};

const std::vector<EmbeddedTemplate>& embedded_templates();

}  // namespace anymorph::morph::detail
