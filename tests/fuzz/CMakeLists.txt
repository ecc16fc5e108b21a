# Fuzzing (docs/fuzzing.md). Always: test_fuzz_regressions replays the committed corpus and
# regression inputs through the targets' contracts (tests/fuzz/harness.hpp). With
# -DSIGHTLINE_BUILD_FUZZERS=ON (clang): the libFuzzer binaries fuzz_<target> and the ctest
# `fuzz.<target>` (label "fuzz") that runs each for SIGHTLINE_FUZZ_SECONDS from the corpus.
# The tools' target (tools_harness.hpp) parses sightline_fly's flags with the tool's own option
# declarations (examples/fly_options.hpp, CLI11).
find_package(CLI11 REQUIRED)
function(sightline_fuzz_uses_tools target)
  target_link_libraries(${target} PRIVATE CLI11::CLI11)
  target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR}/examples)
endfunction()

sightline_add_test(test_fuzz_regressions test_fuzz_regressions.cpp)
target_compile_definitions(test_fuzz_regressions PRIVATE SIGHTLINE_FUZZ_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
sightline_fuzz_uses_tools(test_fuzz_regressions)

if(SIGHTLINE_BUILD_FUZZERS)
  set(SIGHTLINE_FUZZ_SECONDS 25 CACHE STRING "Seconds each fuzz.<target> test fuzzes")
  foreach(target IN ITEMS scenario solver tools)
    add_executable(fuzz_${target} fuzz_${target}.cpp)
    target_link_libraries(fuzz_${target} PRIVATE Sightline::sightline)
    target_include_directories(fuzz_${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
    target_compile_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
    target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
    sightline_set_warnings(fuzz_${target})
    if(target STREQUAL "tools")
      sightline_fuzz_uses_tools(fuzz_${target})
    endif()
    # New inputs go to a scratch directory (first), the committed seeds are only read.
    set(work ${CMAKE_CURRENT_BINARY_DIR}/work/${target})
    file(MAKE_DIRECTORY ${work})
    add_test(NAME fuzz.${target}
             COMMAND fuzz_${target} -max_total_time=${SIGHTLINE_FUZZ_SECONDS} -timeout=10 -rss_limit_mb=2048
                     -print_final_stats=1 -artifact_prefix=${CMAKE_CURRENT_BINARY_DIR}/crash-${target}-
                     ${work} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${target})
    math(EXPR limit "${SIGHTLINE_FUZZ_SECONDS} * 3 + 60")
    set_tests_properties(fuzz.${target} PROPERTIES LABELS fuzz TIMEOUT ${limit})
  endforeach()
endif()
