# The Python module `sightline` (docs/python.md): one pybind11 translation unit,
# sightline_py.cpp, built as sightline/_sightline*.so beside sightline/__init__.py in
# build/python, so that `PYTHONPATH=build/python /usr/bin/python3 -c "import sightline"` works;
# `cmake --install` puts the package under SIGHTLINE_PYTHON_INSTALL_DIR of the prefix.
find_package(Python3 COMPONENTS Interpreter Development REQUIRED)
find_package(pybind11 CONFIG REQUIRED)  # Debian: python3-pybind11 (its CMake config)

set(SIGHTLINE_PYTHON_INSTALL_DIR
    ${CMAKE_INSTALL_LIBDIR}/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/site-packages
    CACHE STRING "Where under the install prefix the package sightline goes (a PYTHONPATH entry)")

set(package_dir ${CMAKE_CURRENT_BINARY_DIR}/sightline)
# NO_EXTRAS: no link-time optimisation (minutes of link on two cores) and no strip; visibility
# is set below, as pybind11 asks.
pybind11_add_module(sightline_python MODULE NO_EXTRAS sightline_py.cpp)
target_link_libraries(sightline_python PRIVATE Sightline::sightline)
# examples/campaign_table.hpp: the tool's table.md, shared so the two cannot drift apart.
target_include_directories(sightline_python PRIVATE ${PROJECT_SOURCE_DIR}/examples)
sightline_set_warnings(sightline_python)
set_target_properties(sightline_python PROPERTIES
  OUTPUT_NAME _sightline
  LIBRARY_OUTPUT_DIRECTORY ${package_dir}
  CXX_VISIBILITY_PRESET hidden
  VISIBILITY_INLINES_HIDDEN ON
  # Installed: libsightline is in <prefix>/lib, three levels up from lib/pythonX.Y/site-packages/sightline.
  INSTALL_RPATH "$ORIGIN/../../..")
# A static libsightline goes into a shared module: it must be position independent.
set_target_properties(sightline PROPERTIES POSITION_INDEPENDENT_CODE ON)

# The pure-Python part of the package, copied beside the extension at build time.
set(python_sources ${CMAKE_CURRENT_SOURCE_DIR}/sightline/__init__.py)
add_custom_command(TARGET sightline_python POST_BUILD
  COMMAND ${CMAKE_COMMAND} -E copy_if_different ${python_sources} ${package_dir}
  COMMENT "Copying the sightline package's Python files" VERBATIM)

install(TARGETS sightline_python LIBRARY DESTINATION ${SIGHTLINE_PYTHON_INSTALL_DIR}/sightline)
install(FILES ${python_sources} DESTINATION ${SIGHTLINE_PYTHON_INSTALL_DIR}/sightline)

# ---- Tests: pytest under Debian's interpreter, label "python" (run by `ctest -LE heavy`) ----
# They compare with the tools, so they need the examples.
if(SIGHTLINE_BUILD_TESTS AND SIGHTLINE_BUILD_EXAMPLES AND (NOT DEFINED BUILD_TESTING OR BUILD_TESTING))
  set(test_env
      PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR}
      PYTHONDONTWRITEBYTECODE=1  # no __pycache__ in the source tree
      MPLBACKEND=Agg
      SIGHTLINE_FLY=$<TARGET_FILE:sightline_fly>
      SIGHTLINE_CAMPAIGN=$<TARGET_FILE:sightline_campaign>
      SIGHTLINE_SCENARIOS=${PROJECT_SOURCE_DIR}/examples/scenarios
      SIGHTLINE_TEST_OUT=${CMAKE_CURRENT_BINARY_DIR}/test_out)
  foreach(name IN ITEMS scenario fly campaign controller)
    add_test(NAME python.${name}
             COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider
                     ${CMAKE_CURRENT_SOURCE_DIR}/tests/test_${name}.py)
    set_tests_properties(python.${name} PROPERTIES LABELS "python" ENVIRONMENT "${test_env}" TIMEOUT 600)
  endforeach()
  # Importable from an install prefix (what docs/python.md tells users), not only from the build tree.
  add_test(NAME python.install
           COMMAND ${CMAKE_COMMAND} -DBUILD=${PROJECT_BINARY_DIR} -DPREFIX=${CMAKE_CURRENT_BINARY_DIR}/install_test
                   -DSITE=${SIGHTLINE_PYTHON_INSTALL_DIR} -DPYTHON=${Python3_EXECUTABLE}
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/install_test.cmake)
  set_tests_properties(python.install PROPERTIES LABELS "python" TIMEOUT 300 PASS_REGULAR_EXPRESSION "3 steps")
  # The weight sweep example on a tiny campaign: 3 weights x 4 flights, table and plot.
  add_test(NAME python.tune
           COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/examples/python/tune.py --flights 4
                   --weights 0 1000 1e6 --out ${CMAKE_CURRENT_BINARY_DIR}/tune_test)
  set_tests_properties(python.tune PROPERTIES LABELS "python" ENVIRONMENT "${test_env}" TIMEOUT 600
                       PASS_REGULAR_EXPRESSION "wrote .*failure_rate.png")
endif()
