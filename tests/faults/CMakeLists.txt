# Fault suite (issue 9): the real binaries on loopback, one injected fault per test.
# Run: ctest --test-dir build -L faults --output-on-failure
find_package(cppzmq REQUIRED)
add_executable(faults_tests faults_test.cpp ${CMAKE_CURRENT_SOURCE_DIR}/../server/test_support.cpp)
target_include_directories(faults_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../server)
target_link_libraries(faults_tests PRIVATE markerfill::server markerfill::keys markerfill::formats
                                           markerfill_test_child_process cppzmq
                                           GTest::gtest GTest::gtest_main Threads::Threads)
target_compile_definitions(faults_tests PRIVATE
  MARKERFILL_TEST_DATA_DIR="${MARKERFILL_TEST_DATA_DIR}"
  MARKERFILLD_PATH="$<TARGET_FILE:markerfilld>" MARKERFILL_PATH="$<TARGET_FILE:markerfill>")
# Sanitizer builds: the RLIMIT_AS case is skipped (no room for the shadow memory).
if(MARKERFILL_SANITIZE OR MARKERFILL_TSAN)
  target_compile_definitions(faults_tests PRIVATE MARKERFILL_SANITIZED=1)
endif()
markerfill_configure_target(faults_tests)
add_dependencies(faults_tests markerfilld markerfill)
gtest_discover_tests(faults_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS faults TIMEOUT 120)
