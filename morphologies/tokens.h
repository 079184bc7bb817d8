// Morphology tokens (docs/benchmark.md, Tokens): a token names a sensor or a motor, not its
// position in the vector. Families own disjoint ranges, in the fixed order cheetah, walker,
// humanoid, hopper, custom:
//   observation: cheetah [0,133) walker [133,266) humanoid [266,437) hopper [437,532)
//                custom [532,1140) (kMaxCustomBodies bodies by pre-order index)
//   action:      cheetah [0,6) walker [6,12) humanoid [12,20) hopper [20,24)
//                custom [24,55) (kMaxCustomBodies - 1 motors by actuator order)
// A custom robot with more bodies than kMaxCustomBodies is rejected with a clear error.
#pragma once

#include <string>
#include <vector>

#include "morphologies/morphology.h"

namespace anymorph::morph {

inline constexpr int kObsPerBody = 19;
inline constexpr int kMaxCustomBodies = 32;

// One token per observation value: 19 per body, bodies in pre-order.
std::vector<int> observation_tokens(const Morphology& m);
// One token per motor, in actuator order.
std::vector<int> action_tokens(const Morphology& m);
// Sizes of the token vocabularies (all families including custom).
int obs_vocab_size();
int act_vocab_size();
// First observation / action token of a family ("cheetah" ... "custom").
int obs_token_offset(const std::string& family);
int act_token_offset(const std::string& family);
// 19 x number of bodies.
int observation_size(const Morphology& m);
// Number of motors.
int action_size(const Morphology& m);

}  // namespace anymorph::morph
