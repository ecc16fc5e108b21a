# libsightline: the header library plus the few compiled parts (Ipopt adapter, file I/O, the
# paper's solver instantiated once: solvers/paper_rti_solver.hpp, closed-loop simulation).
set(SIGHTLINE_GENERATED_CONFIG_HEADER ${PROJECT_BINARY_DIR}/include/sightline/config.hpp)
set(SIGHTLINE_GENERATED_CONFIG_HEADER ${SIGHTLINE_GENERATED_CONFIG_HEADER} PARENT_SCOPE)
set(SIGHTLINE_HAS_IPOPT ${SIGHTLINE_WITH_IPOPT})
configure_file(${PROJECT_SOURCE_DIR}/cmake/config.hpp.in ${SIGHTLINE_GENERATED_CONFIG_HEADER} @ONLY)

add_library(sightline
  version.cpp
  weights.cpp
  dense_qp.cpp
  paper_rti_solver.cpp
)
if(SIGHTLINE_WITH_IPOPT)
  target_link_libraries(sightline PRIVATE PkgConfig::IPOPT)
  target_sources(sightline PRIVATE ipopt_solver.cpp)
endif()
add_library(Sightline::sightline ALIAS sightline)
target_compile_features(sightline PUBLIC cxx_std_20)
target_include_directories(sightline PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(sightline PUBLIC Eigen3::Eigen fmt::fmt)
set_target_properties(sightline PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR}
                                           EXPORT_NAME sightline)
sightline_set_warnings(sightline)

# Scenario files (YAML): the only translation unit that includes yaml-cpp.
target_sources(sightline PRIVATE scenario_io.cpp)
target_link_libraries(sightline PRIVATE yaml-cpp)

# The closed-loop simulation (flight and soak): compiled once here, so the tools and tests that
# fly scenarios do not each instantiate the solver, the plant and the attitude controller.
target_sources(sightline PRIVATE sim/attitude_controller.cpp sim/flight.cpp sim/soak.cpp)

# Fixed-size Eigen members change their alignment with the instruction set (16 bytes for
# x86-64, 32 with AVX, 64 with AVX-512), and Scenario, FlightLog, Flight and Soak cross the
# library's boundary: whatever links a native libsightline is compiled native too.
if(SIGHTLINE_NATIVE)
  target_compile_options(sightline INTERFACE -march=native)
endif()

# The flight replay page (sim/replay.hpp): its template, its script and three.js are embedded
# as byte arrays, so the installed library writes the page with no data files beside it.
set(replay_assets ${CMAKE_CURRENT_SOURCE_DIR}/sim/replay/replay.html ${CMAKE_CURRENT_SOURCE_DIR}/sim/replay/replay.js
                  ${PROJECT_SOURCE_DIR}/third_party/three/three.min.js)
set(replay_assets_cpp ${CMAKE_CURRENT_BINARY_DIR}/generated/replay_assets.cpp)
string(REPLACE ";" "|" replay_assets_arg "${replay_assets}")  # embed_files.cmake splits at |
add_custom_command(OUTPUT ${replay_assets_cpp}
  COMMAND ${CMAKE_COMMAND} -DOUT=${replay_assets_cpp} "-DNAMES=kReplayTemplate|kReplayScript|kThreeJs"
          "-DFILES=${replay_assets_arg}" -P ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
  DEPENDS ${replay_assets} ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
  COMMENT "Embedding the replay page's files" VERBATIM)
target_sources(sightline PRIVATE sim/replay.cpp ${replay_assets_cpp})
