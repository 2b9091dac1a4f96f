cmake_minimum_required(VERSION 3.25)
project(palpa VERSION 0.1.0 LANGUAGES CXX
  DESCRIPTION "Robotic assistance for ultrasound elastography")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(PALPA_WERROR "Treat compiler warnings as errors (on in CI)" OFF)
option(PALPA_BUILD_TESTS "Build the tests" ON)
option(PALPA_BUILD_BENCH "Build the benchmarks" ON)
set(PALPA_SANITIZE "" CACHE STRING "Sanitizers for the whole build, e.g. address,undefined (scripts/sanitize.sh)")
if(PALPA_SANITIZE)
  add_compile_options(-fsanitize=${PALPA_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${PALPA_SANITIZE})
endif()
# libFuzzer harnesses (fuzz/): the harnesses and the library sources they
# exercise get the fuzzer's coverage instrumentation (fuzzer-no-link; the
# COVERAGE list of each palpa_add_fuzzer in fuzz/CMakeLists.txt), only the
# harness binaries link libFuzzer (-fsanitize=fuzzer). Use with
# PALPA_SANITIZE=address,undefined (scripts/sanitize.sh), whose runtime also
# serves that instrumentation in the test executables.
option(PALPA_FUZZ "Build the libFuzzer harnesses in fuzz/ (clang only)" OFF)
if(PALPA_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "PALPA_FUZZ=ON needs clang++ (libFuzzer), not ${CMAKE_CXX_COMPILER_ID}")
  endif()
endif()

# ccache (Debian package) when present: a rebuild of an unchanged translation
# unit, in this tree or another clone or worktree of it, costs a cache look-up.
# CCACHE_BASEDIR makes the paths relative, so clones in other folders share
# the cache.
option(PALPA_CCACHE "Compile through ccache when it is installed" ON)
find_program(PALPA_CCACHE_PROGRAM ccache)
if(PALPA_CCACHE AND PALPA_CCACHE_PROGRAM AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CMAKE_COMMAND} -E env CCACHE_BASEDIR=${PROJECT_SOURCE_DIR}
    ${PALPA_CCACHE_PROGRAM})
endif()

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(PalpaHelpers)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)

add_subdirectory(src/palpa)
add_subdirectory(apps/palpa)

if(PALPA_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  add_subdirectory(tests)
endif()
if(PALPA_BUILD_TESTS OR PALPA_FUZZ)
  add_subdirectory(fuzz)
endif()
if(PALPA_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
