# anymorph_core: the lowest folder, headers only: the random-number generator and seed streams
# every other folder shares (core/rng.h).
add_library(anymorph_core INTERFACE)
target_include_directories(anymorph_core INTERFACE ${CMAKE_SOURCE_DIR})
