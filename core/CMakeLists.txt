# anymorph_core: the lowest folder. Headers only (the random-number generator and seed streams
# every other folder shares, core/rng.h), plus anymorph_build_info: the commit the binary was
# built from (core/build_info.h), regenerated at every build.
add_library(anymorph_core INTERFACE)
target_include_directories(anymorph_core INTERFACE ${CMAKE_SOURCE_DIR})

set(ANYMORPH_BUILD_INFO_CPP ${CMAKE_BINARY_DIR}/generated/build_info.cpp)
add_custom_target(anymorph_build_info_gen
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_SOURCE_DIR} -DOUT=${ANYMORPH_BUILD_INFO_CPP}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/build_info.cmake
  BYPRODUCTS ${ANYMORPH_BUILD_INFO_CPP}
  COMMENT "anymorph: recording the source commit"
  VERBATIM)
add_library(anymorph_build_info STATIC ${ANYMORPH_BUILD_INFO_CPP})
add_dependencies(anymorph_build_info anymorph_build_info_gen)
target_link_libraries(anymorph_build_info PUBLIC anymorph_core)
