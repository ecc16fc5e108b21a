# sightline_set_warnings(<target>): the project's warning policy, errors in CI.
function(sightline_set_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor
                                           -Wold-style-cast -Wcast-align -Woverloaded-virtual)
  if(SIGHTLINE_WARNINGS_AS_ERRORS)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
  if(SIGHTLINE_NATIVE)
    target_compile_options(${target} PRIVATE -march=native)
    # GCC 12 with AVX-512 reports "__Y may be used uninitialized" inside its own
    # avx512fintrin.h, inlined from Eigen's packet reductions (DenseQp, RtiSolver, Ocp): a false
    # positive in compiler headers. Silenced only for native builds, only for GCC.
    if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
      target_compile_options(${target} PRIVATE -Wno-maybe-uninitialized)
    endif()
  endif()
endfunction()
