// What the hand-vectorised float files (softmax.cpp, layernorm.cpp) share: include this first.
// GCC 12's AVX-512 headers initialise their "undefined" vectors from themselves, and once inlined
// into loops over arrays of vectors that trips -Wuninitialized on the header's own lines (GCC bug
// 105593, fixed in later releases; Debian 12 has 12.2). The pragma must precede the first include
// of the intrinsics headers (Eigen's too) to cover their lines, and it holds for the rest of the
// including file.
#pragma once
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ == 12
#pragma GCC diagnostic ignored "-Wuninitialized"
#endif

#ifdef __AVX512F__
#include <immintrin.h>

namespace anymorph::policy::simd {
// Lanes [0, n) of a 16-lane mask, n in [0, 16).
inline __mmask16 tail_mask(int n) {
  return static_cast<__mmask16>((1u << n) - 1u);
}
}  // namespace anymorph::policy::simd
#endif
