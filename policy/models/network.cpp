#include "policy/models/network.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>

#include "morphologies/tokens.h"

namespace anymorph::policy {

void check_limbs(const LimbView& limbs, int n_s, int n_a, const char* who) {
  auto fail = [&](const std::string& what) {
    throw std::invalid_argument(std::string(who) + ": " + what);
  };
  const int nb = static_cast<int>(limbs.parent.size());
  if (nb == 0) fail("needs the body tree (limb view), and got none");
  if (n_s != morph::kObsPerBody * nb)
    fail(std::to_string(n_s) + " observation values for " + std::to_string(nb) +
         " bodies (expected 19 per body)");
  if (static_cast<int>(limbs.motor_body.size()) != n_a)
    fail(std::to_string(limbs.motor_body.size()) + " motor bodies for " + std::to_string(n_a) +
         " actions");
  if (limbs.parent[0] != -1) fail("body 0 must be the root");
  for (int b = 1; b < nb; ++b)
    if (limbs.parent[b] < 0 || limbs.parent[b] >= b)
      fail("body " + std::to_string(b) + " has parent " + std::to_string(limbs.parent[b]) +
           " (bodies must be in pre-order)");
  std::vector<char> seen(nb, 0);
  for (int j = 0; j < n_a; ++j) {
    const int b = limbs.motor_body[j];
    if (b < 1 || b >= nb || seen[b])
      fail("motor " + std::to_string(j) + " drives body " + std::to_string(b) +
           " (each motor drives its own non-root body)");
    seen[b] = 1;
  }
}

std::vector<int> child_counts(std::span<const int> parent) {
  std::vector<int> c(parent.size(), 0);
  for (int p : parent)
    if (p >= 0) ++c.at(static_cast<std::size_t>(p));
  return c;
}

int metadata_int(const std::map<std::string, std::string>& md, const std::string& key,
                 const std::string& path) {
  const auto it = md.find(key);
  if (it == md.end()) throw std::runtime_error(path + ": __metadata__ lacks '" + key + "'");
  try {
    std::size_t used = 0;
    const int v = std::stoi(it->second, &used);
    if (used == it->second.size()) return v;
  } catch (const std::exception&) {
  }
  throw std::runtime_error(path + ": __metadata__ '" + key + "' = '" + it->second +
                           "' is not an integer");
}

double metadata_double(const std::map<std::string, std::string>& md, const std::string& key,
                       const std::string& path, double fallback) {
  const auto it = md.find(key);
  if (it == md.end()) return fallback;
  try {
    std::size_t used = 0;
    const double v = std::stod(it->second, &used);
    if (used == it->second.size() && std::isfinite(v)) return v;
  } catch (const std::exception&) {
  }
  throw std::runtime_error(path + ": __metadata__ '" + key + "' = '" + it->second +
                           "' is not a finite number");
}

std::string metadata_number(double v) {
  char buf[32];
  for (int digits = 6; digits <= 17; ++digits) {
    std::snprintf(buf, sizeof buf, "%.*g", digits, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  return buf;
}

}  // namespace anymorph::policy
