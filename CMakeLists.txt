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
option(MARKERFILL_BUILD_PYTHON "Build the markerfill Python package (needs pybind11-dev, python3-numpy)" ON)
option(MARKERFILL_NATIVE "Optimise for this machine's CPU (-march=native); OFF for binaries that run on other machines" ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(MarkerfillTarget)

# The filter's O(d³) steps are Eigen matrix products: with the CPU's vector units (AVX2, FMA) a
# step at rank 30 and lag 250 takes 0.65× the time (README, Speed). Set for every target in the
# tree, since Eigen's alignment must agree between all code that passes its matrices around.
if(MARKERFILL_NATIVE)
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-march=native MARKERFILL_HAS_MARCH_NATIVE)
  if(MARKERFILL_HAS_MARCH_NATIVE)
    add_compile_options(-march=native)
    if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13
       AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
      # Not AVX-512: GCC 12's AVX-512 intrinsics trip -Wuninitialized inside Eigen (GCC bug
      # 105593), and on the development machine AVX-512 gained little over AVX2 (rank 30,
      # 50 markers: 23 against 28 µs per frame; 43 µs without either).
      add_compile_options(-mno-avx512f)
    endif()
  else()
    message(STATUS "markerfill: the compiler has no -march=native; building for the generic CPU")
  endif()
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)

add_subdirectory(common)
add_subdirectory(engine)
add_subdirectory(formats)
add_subdirectory(protocol)
add_subdirectory(redis)
add_subdirectory(bridges)
add_subdirectory(keys)
add_subdirectory(app)
add_subdirectory(server)
add_subdirectory(clients)
include(ManPages)
if(MARKERFILL_BUILD_PYTHON)
  add_subdirectory(python)
endif()

if(MARKERFILL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(MARKERFILL_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
