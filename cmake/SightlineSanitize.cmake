# SIGHTLINE_SANITIZE: build everything (library, tests, tools) under sanitizers.
#   -DSIGHTLINE_SANITIZE=address,undefined   AddressSanitizer + UndefinedBehaviorSanitizer
#   -DSIGHTLINE_SANITIZE=thread              ThreadSanitizer
# Any runtime error fails the process: UB is not recoverable (-fno-sanitize-recover), and
# cmake/quickstart.sh sets ASAN_OPTIONS/UBSAN_OPTIONS/TSAN_OPTIONS with halt_on_error=1.
# Optimisation is lowered to -O1 with line tables (-g1): quicker to build than -O3, readable
# stack traces, still fast enough to run the suite; NDEBUG stays as the build type sets it.
# Code can ask which sanitizer is on through SIGHTLINE_SANITIZE_ADDRESS / _THREAD (= 1), and
# whether any is through SIGHTLINE_SANITIZED (= 1: tests shrink their instance sets with it).
# SIGHTLINE_BUILD_FUZZERS: the libFuzzer targets of tests/fuzz/ (clang only; docs/fuzzing.md).
set(SIGHTLINE_SANITIZE "" CACHE STRING "Sanitizers: empty, address,undefined or thread")
option(SIGHTLINE_BUILD_FUZZERS "Build the libFuzzer targets in tests/fuzz (needs clang)" OFF)

if(SIGHTLINE_SANITIZE)
  string(REPLACE "," ";" sightline_sanitizers "${SIGHTLINE_SANITIZE}")
  foreach(san IN LISTS sightline_sanitizers)
    if(NOT san MATCHES "^(address|undefined|thread)$")
      message(FATAL_ERROR "SIGHTLINE_SANITIZE: unknown sanitizer '${san}' (use address,undefined or thread)")
    endif()
  endforeach()
  if("thread" IN_LIST sightline_sanitizers AND "address" IN_LIST sightline_sanitizers)
    message(FATAL_ERROR "SIGHTLINE_SANITIZE: thread and address cannot be combined")
  endif()
  set(sightline_san_flags -fsanitize=${SIGHTLINE_SANITIZE} -fno-omit-frame-pointer)
  if("undefined" IN_LIST sightline_sanitizers)
    list(APPEND sightline_san_flags -fno-sanitize-recover=undefined)
  endif()
  add_compile_options(${sightline_san_flags} -O1 -g1)
  add_link_options(${sightline_san_flags})
  add_compile_definitions(SIGHTLINE_SANITIZED=1)
  if("address" IN_LIST sightline_sanitizers)
    add_compile_definitions(SIGHTLINE_SANITIZE_ADDRESS=1)
  endif()
  if("thread" IN_LIST sightline_sanitizers)
    add_compile_definitions(SIGHTLINE_SANITIZE_THREAD=1)
  endif()
  message(STATUS "Sightline: sanitizers ${SIGHTLINE_SANITIZE} (-O1)")
endif()

if(SIGHTLINE_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "SIGHTLINE_BUILD_FUZZERS needs clang (libFuzzer): -DCMAKE_CXX_COMPILER=clang++-14")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)  # coverage feedback from the library's code too
endif()
