# A downstream project that uses an *installed* Sightline, exactly as a user would. Built by
# the package.* tests in tests/CMakeLists.txt against a scratch install prefix.
cmake_minimum_required(VERSION 3.22)
project(SightlineConsumer LANGUAGES CXX)

option(SIGHTLINE_CONSUMER_WERROR "Treat warnings in the consumer's own code as errors" OFF)

find_package(Sightline 0.1 REQUIRED)
message(STATUS "Sightline ${Sightline_VERSION} from ${Sightline_DIR}")

add_executable(sightline_consumer main.cpp)
target_link_libraries(sightline_consumer PRIVATE Sightline::sightline)
target_compile_options(sightline_consumer PRIVATE -Wall -Wextra -Wpedantic)
if(SIGHTLINE_CONSUMER_WERROR)
  target_compile_options(sightline_consumer PRIVATE -Werror)
endif()
