# Tests for server/: real ZeroMQ sockets on tcp://127.0.0.1:* (ephemeral ports).
find_package(cppzmq REQUIRED)
cmake_path(SET _markerfill_repo NORMALIZE "${CMAKE_CURRENT_SOURCE_DIR}/../..")

markerfill_add_test(server_tests
  SOURCES
    test_support.cpp
    config_test.cpp
    stream_processor_test.cpp
    stream_builder_test.cpp
    frame_rejection_notices_test.cpp
    daemon_end_to_end_test.cpp
    daemon_hostile_input_test.cpp
    daemon_process_test.cpp
  LIBS markerfill::server markerfill::formats markerfill_test_child_process cppzmq)
target_compile_definitions(server_tests PRIVATE
  MARKERFILLD_PATH="$<TARGET_FILE:markerfilld>")
add_dependencies(server_tests markerfilld)

# markerfilld --redis against a real redis-server (skipped when it is not installed).
markerfill_add_test(server_fleet_tests
  SOURCES test_support.cpp redis_fleet_test.cpp
  LIBS markerfill::server markerfill::formats markerfill::redis markerfill_test_child_process
       cppzmq)
target_compile_definitions(server_fleet_tests PRIVATE
  MARKERFILLD_PATH="$<TARGET_FILE:markerfilld>" MARKERFILL_CLI_PATH="$<TARGET_FILE:markerfill>")
add_dependencies(server_fleet_tests markerfilld markerfill)
if(MARKERFILL_SANITIZE OR MARKERFILL_TSAN)
  target_compile_definitions(server_fleet_tests PRIVATE MARKERFILL_SANITIZED=1)
  target_compile_definitions(server_tests PRIVATE MARKERFILL_SANITIZED=1)
endif()

# The Python client against the real daemon. Needs numpy and pyzmq (python3-numpy,
# python3-zmq); MARKERFILL_PYTHON3 is found by tests/protocol.
set(_server_python "")
foreach(candidate IN ITEMS "${MARKERFILL_PYTHON3}" /usr/bin/python3)
  if(candidate AND EXISTS "${candidate}" AND NOT _server_python)
    execute_process(COMMAND "${candidate}" -c "import numpy, zmq"
                    RESULT_VARIABLE _server_python_rc OUTPUT_QUIET ERROR_QUIET)
    if(_server_python_rc EQUAL 0)
      set(_server_python "${candidate}")
    endif()
  endif()
endforeach()
if(_server_python)
  add_test(NAME server_python_client
           COMMAND ${_server_python} -B ${CMAKE_CURRENT_SOURCE_DIR}/daemon_python_test.py
                   $<TARGET_FILE:markerfilld> ${_markerfill_repo}/clients/python)
  set_tests_properties(server_python_client PROPERTIES TIMEOUT 60)
else()
  message(STATUS "server: no python3 with numpy and zmq; Python daemon test not added")
endif()

# Hardening policies (sequence, plausibility, admission, endpoints): issue 9.
markerfill_add_test(server_hardening_tests
  SOURCES hardening_test.cpp
  LIBS markerfill::server markerfill::formats)
