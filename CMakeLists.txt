cmake_minimum_required(VERSION 3.25)
project(markerfill VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(MARKERFILL_WERROR "Treat warnings as errors on markerfill targets" OFF)
option(MARKERFILL_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(MARKERFILL_BUILD_TESTS "Build the test suite" ON)
option(MARKERFILL_BUILD_BENCHMARKS "Build the benchmark programs" ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(MarkerfillTarget)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)

add_subdirectory(engine)
add_subdirectory(formats)
add_subdirectory(protocol)
add_subdirectory(server)
add_subdirectory(clients)

if(MARKERFILL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
