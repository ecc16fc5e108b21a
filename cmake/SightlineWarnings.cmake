# sightline_set_warnings(<target>): the project's warning policy, errors in CI.
function(sightline_set_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor
                                           -Wold-style-cast -Wcast-align -Woverloaded-virtual)
  if(SIGHTLINE_WARNINGS_AS_ERRORS)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
  if(SIGHTLINE_NATIVE)
    target_compile_options(${target} PRIVATE -march=native)
  endif()
endfunction()
