find_package(GTest REQUIRED)
include(GoogleTest)
add_custom_target(sightline_tests)  # every gtest binary: what the sanitizer passes build

# sightline_add_test(<name> <source>... [LABELS <label>])
# One gtest binary; its test cases are discovered when ctest runs. Label "heavy" keeps
# campaigns out of the default run (`ctest -LE heavy`).
function(sightline_add_test name)
  cmake_parse_arguments(ARG "" "" "LABELS" ${ARGN})
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE Sightline::sightline GTest::gtest GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)  # tests/support/
  sightline_set_warnings(${name})
  add_dependencies(sightline_tests ${name})
  # One label per test ("unit" unless given): gtest_discover_tests flattens PROPERTIES, so a
  # second label would be read as a property name and silently lost.
  set(label unit)
  if(ARG_LABELS)
    list(LENGTH ARG_LABELS n)
    if(n GREATER 1)
      message(FATAL_ERROR "sightline_add_test(${name}): one label only, got ${ARG_LABELS}")
    endif()
    set(label ${ARG_LABELS})
  endif()
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST PROPERTIES LABELS ${label})
endfunction()

add_subdirectory(core)
add_subdirectory(models)
add_subdirectory(ocp)
add_subdirectory(costs)
add_subdirectory(solvers)
add_subdirectory(sim)
add_subdirectory(fuzz)  # corpus replay; with SIGHTLINE_BUILD_FUZZERS the libFuzzer targets too

# ---- Every public header compiles on its own: one generated translation unit each ----
file(GLOB_RECURSE SIGHTLINE_PUBLIC_HEADERS CONFIGURE_DEPENDS
     RELATIVE ${PROJECT_SOURCE_DIR}/include ${PROJECT_SOURCE_DIR}/include/sightline/*.hpp)
set(header_tus)
foreach(header IN LISTS SIGHTLINE_PUBLIC_HEADERS)
  string(MAKE_C_IDENTIFIER ${header} id)
  set(tu ${CMAKE_CURRENT_BINARY_DIR}/header_check/${id}.cpp)
  file(CONFIGURE OUTPUT ${tu} CONTENT "#include <${header}>\n#include <${header}>  // include guard works\n")
  list(APPEND header_tus ${tu})
endforeach()
add_library(sightline_header_check OBJECT ${header_tus})
target_link_libraries(sightline_header_check PRIVATE Sightline::sightline)
sightline_set_warnings(sightline_header_check)
# Only the compiler's front end matters here (does the header parse and check on its own?):
# -O0 skips optimising the inline code the headers define, which made these TUs the slowest
# of the build. The optimiser-dependent warnings are covered by the real translation units.
target_compile_options(sightline_header_check PRIVATE -O0)

# ---- The installed package works for a consumer: install, configure, build, run ----
set(consumer_prefix ${CMAKE_CURRENT_BINARY_DIR}/consumer/prefix)
set(consumer_build ${CMAKE_CURRENT_BINARY_DIR}/consumer/build)
add_test(NAME package.install
         COMMAND ${CMAKE_COMMAND} --install ${PROJECT_BINARY_DIR} --prefix ${consumer_prefix})
add_test(NAME package.consumer_configure
         COMMAND ${CMAKE_COMMAND} -S ${CMAKE_CURRENT_SOURCE_DIR}/consumer -B ${consumer_build}
                 -DCMAKE_PREFIX_PATH=${consumer_prefix} -DCMAKE_BUILD_TYPE=Release
                 -DCMAKE_CXX_COMPILER=${CMAKE_CXX_COMPILER}
                 -DSIGHTLINE_CONSUMER_WERROR=${SIGHTLINE_WARNINGS_AS_ERRORS})
add_test(NAME package.consumer_build COMMAND ${CMAKE_COMMAND} --build ${consumer_build})
add_test(NAME package.consumer_run COMMAND ${consumer_build}/sightline_consumer)
set_tests_properties(package.install PROPERTIES FIXTURES_SETUP sl_installed LABELS "package")
set_tests_properties(package.consumer_configure PROPERTIES FIXTURES_REQUIRED sl_installed
                     FIXTURES_SETUP sl_configured LABELS "package")
set_tests_properties(package.consumer_build PROPERTIES FIXTURES_REQUIRED "sl_installed;sl_configured"
                     FIXTURES_SETUP sl_built LABELS "package")
set_tests_properties(package.consumer_run PROPERTIES FIXTURES_REQUIRED "sl_installed;sl_built"
                     LABELS "package" PASS_REGULAR_EXPRESSION "consumer ok")

# ---- The installed version file and config: SameMinorVersion, find_dependency, config.hpp ----
# A generated probe project asks the scratch prefix (and nothing else) for a version and
# checks the answer: 0.1 is accepted and brings Eigen3::Eigen, fmt::fmt and the generated
# sightline/config.hpp along; 0.2 and 1.0 are rejected although the config was found, and so
# is 0.0: only that one tells SameMinorVersion from SameMajorVersion or AnyNewerVersion.
# (Variables are prefixed: a plain PREFIX breaks CMake's compiler identification.)
set(probe_src ${CMAKE_CURRENT_BINARY_DIR}/consumer/version_probe)
file(CONFIGURE OUTPUT ${probe_src}/CMakeLists.txt @ONLY CONTENT [=[
cmake_minimum_required(VERSION 3.22)
project(SightlineVersionProbe LANGUAGES CXX)
find_package(Sightline ${PROBE_REQUEST} CONFIG QUIET PATHS ${PROBE_PREFIX} NO_DEFAULT_PATH)
if(PROBE_EXPECT_FOUND)
  if(NOT Sightline_FOUND)
    message(FATAL_ERROR "find_package(Sightline ${PROBE_REQUEST}) failed (considered: ${Sightline_CONSIDERED_VERSIONS})")
  endif()
  foreach(target IN ITEMS Sightline::sightline Eigen3::Eigen fmt::fmt)
    if(NOT TARGET ${target})
      message(FATAL_ERROR "${target} is not defined after find_package(Sightline)")
    endif()
  endforeach()
  get_target_property(dirs Sightline::sightline INTERFACE_INCLUDE_DIRECTORIES)
  set(config_header "")
  foreach(dir IN LISTS dirs)
    if(EXISTS ${dir}/sightline/config.hpp)
      set(config_header ${dir}/sightline/config.hpp)
    endif()
  endforeach()
  if(NOT config_header)
    message(FATAL_ERROR "sightline/config.hpp is not installed under ${dirs}")
  endif()
  message(STATUS "probe: Sightline ${Sightline_VERSION} accepted for ${PROBE_REQUEST}")
else()
  if(Sightline_FOUND)
    message(FATAL_ERROR "find_package(Sightline ${PROBE_REQUEST}) accepted version ${Sightline_VERSION}")
  endif()
  if(NOT Sightline_CONSIDERED_VERSIONS)
    message(FATAL_ERROR "no Sightline config under ${PROBE_PREFIX}: the rejection proves nothing")
  endif()
  message(STATUS "probe: request ${PROBE_REQUEST} rejected (considered ${Sightline_CONSIDERED_VERSIONS})")
endif()
]=])
set(probe_fresh)
if(CMAKE_VERSION VERSION_GREATER_EQUAL 3.24)
  set(probe_fresh --fresh)  # no cached Sightline_DIR from an earlier run decides the answer
endif()
foreach(request IN ITEMS 0.1 0.0 0.2 1.0)
  string(REPLACE "." "_" id ${request})
  if(request STREQUAL "0.1")
    set(expect ON)
  else()
    set(expect OFF)
  endif()
  add_test(NAME package.version_${id}
           COMMAND ${CMAKE_COMMAND} ${probe_fresh} -S ${probe_src} -B ${CMAKE_CURRENT_BINARY_DIR}/consumer/probe_${id}
                   -DPROBE_PREFIX=${consumer_prefix} -DPROBE_REQUEST=${request} -DPROBE_EXPECT_FOUND=${expect}
                   -DCMAKE_CXX_COMPILER=${CMAKE_CXX_COMPILER})
  set_tests_properties(package.version_${id} PROPERTIES FIXTURES_REQUIRED sl_installed LABELS "package")
endforeach()
