find_package(GTest REQUIRED)
include(GoogleTest)

# Source data for golden tests, bundled in the repo (see tests/data/README.md).
set(MARKERFILL_TEST_DATA_DIR ${CMAKE_CURRENT_SOURCE_DIR}/data)

# markerfill_add_test(NAME SOURCES a.cpp b.cpp LIBS markerfill::engine ...)
function(markerfill_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main Threads::Threads)
  target_compile_definitions(${name} PRIVATE
    MARKERFILL_TEST_DATA_DIR="${MARKERFILL_TEST_DATA_DIR}"
    MARKERFILL_SHARED_DATA_DIR="${CMAKE_SOURCE_DIR}/../shared/data")
  markerfill_configure_target(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

add_subdirectory(support)
add_subdirectory(engine)
add_subdirectory(formats)
add_subdirectory(protocol)
add_subdirectory(bridges)
add_subdirectory(keys)
add_subdirectory(app)
add_subdirectory(server)
add_subdirectory(clients)
add_subdirectory(python)
add_subdirectory(faults)
if(MARKERFILL_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
