# Tests for include/sightline/ocp/
sightline_add_test(test_ocp test_ocp.cpp)

# A bad model, cost term or path constraint named in Ocp fails to compile with the concept's
# name. Each file is compiled twice: without SIGHTLINE_COMPILE_FAIL it must build (a target of
# the normal build), with it the build must fail naming the concept (a test that builds the
# target, which is left out of `all`). Label "package": cmake-only, run in the normal pass.
foreach(case IN ITEMS bad_model:DynamicsModel bad_cost_term:CostTerm bad_path_constraint:PathConstraint)
  string(REPLACE ":" ";" parts ${case})
  list(GET parts 0 name)
  list(GET parts 1 concept)
  add_library(compile_ok_${name} OBJECT compile_fail/${name}.cpp)
  target_link_libraries(compile_ok_${name} PRIVATE Sightline::sightline)
  sightline_set_warnings(compile_ok_${name})
  add_library(compile_fail_${name} OBJECT EXCLUDE_FROM_ALL compile_fail/${name}.cpp)
  target_link_libraries(compile_fail_${name} PRIVATE Sightline::sightline)
  target_compile_definitions(compile_fail_${name} PRIVATE SIGHTLINE_COMPILE_FAIL)
  add_test(NAME concepts.${name}
           COMMAND ${CMAKE_COMMAND} --build ${PROJECT_BINARY_DIR} --target compile_fail_${name})
  set_tests_properties(concepts.${name} PROPERTIES LABELS "package"
                       PASS_REGULAR_EXPRESSION "(satisfaction of|static assertion failed: sightline::Ocp:).*${concept}")
endforeach()
