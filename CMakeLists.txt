cmake_minimum_required(VERSION 3.22)
project(Sightline VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Perception-aware NMPC for multirotor UAVs")

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SIGHTLINE_BUILD_TESTS "Build the test suite" ON)
option(SIGHTLINE_BUILD_EXAMPLES "Build the example programs and tools" ON)
option(SIGHTLINE_BUILD_BENCHMARKS "Build the Google Benchmark suite" ON)
option(SIGHTLINE_WITH_IPOPT "Build the Ipopt reference/fallback solver" ON)
option(SIGHTLINE_WARNINGS_AS_ERRORS "Treat compiler warnings as errors (CI)" OFF)
option(SIGHTLINE_NATIVE "Compile with -march=native (not portable; changes results bitwise)" OFF)
option(BUILD_SHARED_LIBS "Build libsightline as a shared library" ON)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# Release is -O3 already; we never use -ffast-math (it changes IEEE semantics the solver relies on).

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(SightlineWarnings)
include(SightlineSanitize)  # SIGHTLINE_SANITIZE, SIGHTLINE_BUILD_FUZZERS

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(fmt REQUIRED)
find_package(yaml-cpp REQUIRED)  # scenario files; only src/scenario_io.cpp sees its headers
if(SIGHTLINE_WITH_IPOPT)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
endif()

add_subdirectory(src)

if(SIGHTLINE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SIGHTLINE_BUILD_EXAMPLES)
  add_subdirectory(examples)
endif()
if(SIGHTLINE_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()

# ---- The Python module `sightline` (pybind11, for Debian's /usr/bin/python3): docs/python.md ----
# On by default when pybind11 and the Python headers are found; off by default in the sanitizer
# and fuzz builds (they build only the C++ tests, and ctest there must not find Python tests).
set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "The Python the module is built for")
set(sightline_python_default OFF)
if(NOT SIGHTLINE_SANITIZE AND NOT SIGHTLINE_BUILD_FUZZERS)
  find_package(Python3 COMPONENTS Interpreter Development QUIET)
  if(Python3_FOUND)
    find_package(pybind11 CONFIG QUIET)
    if(pybind11_FOUND)
      set(sightline_python_default ON)
    endif()
  endif()
endif()
option(SIGHTLINE_PYTHON "Build the Python module sightline (needs python3-pybind11, python3-dev)"
       ${sightline_python_default})
if(SIGHTLINE_PYTHON)
  add_subdirectory(python)
endif()

# ---- Installation and package ----
install(DIRECTORY include/sightline DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES ${SIGHTLINE_GENERATED_CONFIG_HEADER} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/sightline)
install(TARGETS sightline EXPORT SightlineTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})  # include dir: INSTALL_INTERFACE in src/
set(SIGHTLINE_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/Sightline)
install(EXPORT SightlineTargets NAMESPACE Sightline:: DESTINATION ${SIGHTLINE_CMAKE_DIR})
configure_package_config_file(cmake/SightlineConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/SightlineConfig.cmake INSTALL_DESTINATION ${SIGHTLINE_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/SightlineConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/SightlineConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/SightlineConfigVersion.cmake
        DESTINATION ${SIGHTLINE_CMAKE_DIR})
