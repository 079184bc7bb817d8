cmake_minimum_required(VERSION 3.20)
project(anymorph VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(ANYMORPH_NATIVE "Tune for this CPU (-march=native); turn off for portable binaries" ON)
option(ANYMORPH_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(ANYMORPH_BUILD_TESTS "Build the Catch2 test suite" ON)
# Tests read ../shared (fixtures, reference masses) only through this variable.
set(ANYMORPH_SHARED_DIR "${CMAKE_SOURCE_DIR}/../shared" CACHE PATH "Path to the read-only shared/ folder used by tests")

add_compile_options(-Wall -Wextra)
if(CMAKE_BUILD_TYPE STREQUAL "Release")
  add_compile_options(-O3)
endif()
if(ANYMORPH_NATIVE)
  add_compile_options(-march=native)
endif()
if(ANYMORPH_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
  # New elements of policy buffers start as NaN, so a read before the first write fails a test.
  add_compile_definitions(ANYMORPH_POISON_BUFFERS)
endif()

find_package(PkgConfig REQUIRED)
# Debian's BulletConfig.cmake is broken (names a missing BulletInverseDynamics): use pkg-config.
pkg_check_modules(BULLET REQUIRED IMPORTED_TARGET bullet-float64)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(tinyxml2 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(Threads REQUIRED)

add_subdirectory(core)
add_subdirectory(morphologies)
add_subdirectory(sim)
add_subdirectory(policy)
add_subdirectory(rl)
add_subdirectory(tools)
# The Python module (python/README.md); after the libraries it links, before the tests that run it.
add_subdirectory(python)

if(ANYMORPH_BUILD_TESTS)
  enable_testing()
  find_package(Catch2 2 REQUIRED)
  add_subdirectory(tests)
endif()
