// Which source this binary was built from, for run records: a run is reproducible only with the
// binary that made it, since float results change in their last bits between versions.
#pragma once

namespace anymorph::core {

// The git commit of the checkout at build time, with " + uncommitted changes" when tracked files
// differed from it, or "unknown (...)" outside a git checkout.
const char* source_commit();

}  // namespace anymorph::core
