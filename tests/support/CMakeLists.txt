# Child processes and free ports for the tests and benchmarks that run real binaries.
add_library(markerfill_test_child_process STATIC child_process.cpp)
target_include_directories(markerfill_test_child_process PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(markerfill_test_child_process PUBLIC Threads::Threads)
markerfill_configure_target(markerfill_test_child_process)
