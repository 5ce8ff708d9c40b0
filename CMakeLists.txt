cmake_minimum_required(VERSION 3.25)
project(kessel VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(KESSEL_WERROR "Treat warnings as errors (CI)" OFF)
option(KESSEL_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(KESSEL_BUILD_TESTS "Build the doctest suite" ON)
option(KESSEL_BUILD_BENCHMARKS "Build the benchmark programs" ON)
option(KESSEL_FUZZ "Build tests/fuzz as libFuzzer fuzzers (clang; scripts/fuzz.sh)" OFF)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(KesselModule)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Boost 1.74 REQUIRED)            # Boost.Random is header-only
find_package(nlohmann_json 3.10 REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C HL)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(Threads REQUIRED)               # the independent SMC runs (src/smc/runs.cpp)
find_package(KLU REQUIRED)                   # cmake/FindKLU.cmake (SuiteSparse)
# Ranks across nodes (src/dist): AUTO builds with MPI when found (Debian: libopenmpi-dev).
set(KESSEL_MPI AUTO CACHE STRING "Build with MPI: AUTO (when found), ON or OFF")
set_property(CACHE KESSEL_MPI PROPERTY STRINGS AUTO ON OFF)
set(KESSEL_WITH_MPI OFF)
if(NOT KESSEL_MPI STREQUAL "OFF")
  if(KESSEL_MPI STREQUAL "ON")
    find_package(MPI REQUIRED COMPONENTS CXX)
  else()
    find_package(MPI COMPONENTS CXX)
  endif()
  set(KESSEL_WITH_MPI ${MPI_CXX_FOUND})
endif()
message(STATUS "kessel: MPI ranks ${KESSEL_WITH_MPI}")

# Warnings and sanitizers live in interface targets linked by every module.
add_library(kessel_warnings INTERFACE)
target_compile_options(kessel_warnings INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wold-style-cast
  -Wcast-align -Woverloaded-virtual -Wnull-dereference
  $<$<BOOL:${KESSEL_WERROR}>:-Werror>)

add_library(kessel_sanitizers INTERFACE)
if(KESSEL_SANITIZE)
  target_compile_options(kessel_sanitizers INTERFACE
    -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(kessel_sanitizers INTERFACE -fsanitize=address,undefined)
endif()

if(KESSEL_FUZZ)  # coverage for libFuzzer in every module, and the sanitizers (tests/fuzz)
  target_compile_options(kessel_sanitizers INTERFACE
    -fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
  target_link_options(kessel_sanitizers INTERFACE -fsanitize=address,undefined)
endif()

add_library(kessel_options INTERFACE)
target_link_libraries(kessel_options INTERFACE kessel_warnings kessel_sanitizers)
target_include_directories(kessel_options INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_definitions(kessel_options INTERFACE
  KESSEL_VERSION="${PROJECT_VERSION}" EIGEN_MPL2_ONLY)
# No multiply-add contracted into an FMA, whatever -march a build adds: runs in lanes
# (src/lpn/lanes.hpp) repeat the scalar path's operations to the bit.
target_compile_options(kessel_options INTERFACE -ffp-contract=off)

add_subdirectory(src/lpn)
add_subdirectory(src/smc)
add_subdirectory(src/optim)
add_subdirectory(src/io)
add_subdirectory(src/dist)
add_subdirectory(src/app)

# The single executable sits at the top of the build tree.
set_target_properties(kessel PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

# `cmake --install build --prefix P`: P/bin/kessel and the report's Python package in
# P/share/kessel/python, where kessel looks for it first (app/report_command.hpp).
install(TARGETS kessel RUNTIME DESTINATION bin)
install(DIRECTORY python/ DESTINATION share/kessel/python PATTERN "__pycache__" EXCLUDE)

if(KESSEL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(KESSEL_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
