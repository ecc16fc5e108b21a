# sightline_set_warnings(<target>): the project's warning policy, errors in CI.
function(sightline_set_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor
                                           -Wold-style-cast -Wcast-align -Woverloaded-virtual)
  if(SIGHTLINE_WARNINGS_AS_ERRORS)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
  if(SIGHTLINE_NATIVE)
    target_compile_options(${target} PRIVATE -march=native)
    # GCC 12 with AVX-512 reports "__Y is used uninitialized" / "may be used uninitialized"
    # inside its own avx512fintrin.h (`__m256d __Y = __Y;` in _mm256_undefined_pd), inlined from
    # Eigen's packet reductions (DenseQp, RtiSolver, Ocp), and "array subscript __m512d_u[1] is
    # partly outside array bounds" for AVX-512 packet loads in dynamic-size blocks of small
    # fixed-size Jacobians, on paths guarded at run time: false positives in compiler headers.
    # Silenced only for native builds, only for GCC.
    if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
      target_compile_options(${target} PRIVATE -Wno-uninitialized -Wno-maybe-uninitialized -Wno-array-bounds)
    endif()
  endif()
endfunction()
