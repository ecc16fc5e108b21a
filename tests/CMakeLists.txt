find_package(GTest REQUIRED)
include(GoogleTest)

# sightline_add_test(<name> <source>... [LABELS <label>...])
# One gtest binary; its test cases are discovered when ctest runs. Label "heavy" keeps
# campaigns out of the default run (`ctest -LE heavy`).
function(sightline_add_test name)
  cmake_parse_arguments(ARG "" "" "LABELS" ${ARGN})
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE Sightline::sightline GTest::gtest GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  sightline_set_warnings(${name})
  set(labels unit ${ARG_LABELS})
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST PROPERTIES LABELS "${labels}")
endfunction()

add_subdirectory(core)
add_subdirectory(models)
add_subdirectory(costs)
add_subdirectory(solvers)
add_subdirectory(sim)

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

# ---- The installed package works for a consumer: install, configure, build, run ----
set(consumer_prefix ${CMAKE_CURRENT_BINARY_DIR}/consumer/prefix)
set(consumer_build ${CMAKE_CURRENT_BINARY_DIR}/consumer/build)
add_test(NAME package.install
         COMMAND ${CMAKE_COMMAND} --install ${PROJECT_BINARY_DIR} --prefix ${consumer_prefix})
add_test(NAME package.consumer_configure
         COMMAND ${CMAKE_COMMAND} -S ${CMAKE_CURRENT_SOURCE_DIR}/consumer -B ${consumer_build}
                 -DCMAKE_PREFIX_PATH=${consumer_prefix} -DCMAKE_BUILD_TYPE=Release
                 -DCMAKE_CXX_COMPILER=${CMAKE_CXX_COMPILER})
add_test(NAME package.consumer_build COMMAND ${CMAKE_COMMAND} --build ${consumer_build})
add_test(NAME package.consumer_run COMMAND ${consumer_build}/sightline_consumer)
set_tests_properties(package.install PROPERTIES FIXTURES_SETUP sl_installed LABELS "package")
set_tests_properties(package.consumer_configure PROPERTIES FIXTURES_REQUIRED sl_installed
                     FIXTURES_SETUP sl_configured LABELS "package")
set_tests_properties(package.consumer_build PROPERTIES FIXTURES_REQUIRED "sl_installed;sl_configured"
                     FIXTURES_SETUP sl_built LABELS "package")
set_tests_properties(package.consumer_run PROPERTIES FIXTURES_REQUIRED "sl_installed;sl_built"
                     LABELS "package" PASS_REGULAR_EXPRESSION "consumer ok")
