# Benchmarks (Google Benchmark): the real-time iteration along a recorded flight, its parts,
# full convergence against Ipopt and closed-loop throughput. Results and how to run them:
# docs/performance.md. Two binaries keep the build light; each has one translation unit
# (bench_common.hpp defines the counting operator new).
find_package(benchmark REQUIRED)

# sightline_add_benchmark(<name> <source> <smoke filter>): one benchmark binary, and a ctest
# smoke test (label "benchmark") that runs the quick subset `filter` briefly so it cannot rot.
function(sightline_add_benchmark name source filter)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE Sightline::sightline benchmark::benchmark)
  # tests/support/heap_hooks.hpp: the counting heap hooks the tests use too
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/tests)
  sightline_set_warnings(${name})
  if(SIGHTLINE_BUILD_TESTS AND (NOT DEFINED BUILD_TESTING OR BUILD_TESTING))
    add_test(NAME benchmark.${name}
             COMMAND ${name} --benchmark_min_time=0.01 "--benchmark_filter=${filter}")
    # A benchmark whose data is not what it claims (see SkipWithError in the sources) fails it.
    set_tests_properties(benchmark.${name} PROPERTIES LABELS "benchmark" TIMEOUT 60
                         FAIL_REGULAR_EXPRESSION "ERROR OCCURRED")
  endif()
endfunction()

sightline_add_benchmark(sightline_bench_rti bench_rti.cpp
  "^(RtiStep|RtiFeedback)/N:10/obstacles:3/|^ClosedLoop/|^FullSolve/obstacles:0/|^SteadyClockNow$")
sightline_add_benchmark(sightline_bench_parts bench_parts.cpp
  "^(Rk4Sensitivities|Rk4NoSensitivities|Rk4Curvature|Linearize|Condense|CondenseRiccatiFactor|FeedbackVectors|FeedbackVectorsRiccatiFactor|Expand)/N:10$|^(NodeQuadratic|PathRows|CostCurvature)/obstacles:3$|^Term/|^Qp[A-Za-z]+/N:10/|^Reference/EigenLlt/N:10/|^Reference/Product/")
