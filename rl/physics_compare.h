// Bullet against MuJoCo on the same bodies: the zero and random policies' returns, episode
// lengths and reasons for ending on each backend, and how far a zero-action episode from one
// initial state drifts apart between the two. `anymorph sim compare` prints it; the Bullet
// calibration (docs/physics.md) is judged by it.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "morphologies/morphology.h"
#include "rl/stats.h"

namespace anymorph::rl {

struct PhysicsCompareOptions {
  std::vector<std::string> policies{"zero", "random"};
  int episodes = 50;             // per body, policy and backend
  uint64_t seed = 1'000'003;     // episode seeds, as evaluation's
  int threads = 2;               // bodies run side by side
  double drift_seconds = 1.0;    // simulated time over which the drift is measured
  double rel_tolerance = 0.15;   // the calibration goal: within 15% of MuJoCo's mean ...
  double return_tolerance = 10;  // ... or within this many return units
};

struct BackendStats {
  MeanCI ret;
  MeanCI length;
  std::map<std::string, int> ended;  // "time limit", "height", "angle", "unbounded", "nonfinite"
};

struct PolicyCompare {
  std::string policy;
  BackendStats bullet, mujoco;
  bool return_ok = false;  // within the goal, or the difference inside its 95% CI
  bool length_ok = false;
};

// Largest gap between the two backends over the first drift_seconds of a zero-action episode
// from the same initial state (or until either episode ends).
struct Drift {
  double seconds = 0;     // simulated time compared
  double torso = 0;       // m, root (x, z) distance
  double root_angle = 0;  // rad
  double joints = 0;      // rad, largest hinge difference
};

struct BodyCompare {
  std::string name, family;
  std::vector<PolicyCompare> policies;
  Drift drift;
};

// Throws std::runtime_error when this build has no MuJoCo backend.
std::vector<BodyCompare> compare_physics(const std::vector<morph::Morphology>& morphs,
                                         const PhysicsCompareOptions& opt);

// Whether Bullet's mean matches MuJoCo's: within rel x |mujoco| or abs_tol, or the difference
// inside the 95% CI of the difference of the two means.
bool means_match(const MeanCI& bullet, const MeanCI& mujoco, double rel, double abs_tol);
// The category of an episode's end reason, as BackendStats::ended counts it.
std::string end_category(const std::string& reason);

std::string compare_table(const std::vector<BodyCompare>& rows);
std::string compare_json(const std::vector<BodyCompare>& rows, const PhysicsCompareOptions& opt);

}  // namespace anymorph::rl
