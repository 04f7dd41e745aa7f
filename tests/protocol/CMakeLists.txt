# Tests for protocol/.
cmake_path(SET _markerfill_repo NORMALIZE "${CMAKE_CURRENT_SOURCE_DIR}/../..")
markerfill_add_test(protocol_tests
  SOURCES
    test_support.cpp
    header_test.cpp
    frame_test.cpp
    input_frame_test.cpp
    json_messages_test.cpp
    topic_test.cpp
    hostile_input_test.cpp
    golden_example_test.cpp
    latency_histogram_test.cpp
  LIBS markerfill::protocol)
target_compile_definitions(protocol_tests PRIVATE
  MARKERFILL_PROTOCOL_README="${_markerfill_repo}/protocol/README.md"
  MARKERFILL_PROTOCOL_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")

# Golden bytes from the C++ encoder for the Python client's unit test.
add_executable(protocol_python_fixture_writer python_fixture_writer.cpp test_support.cpp)
target_link_libraries(protocol_python_fixture_writer PRIVATE markerfill::protocol)
markerfill_configure_executable(protocol_python_fixture_writer)

markerfill_find_python3()  # cmake/MarkerfillTarget.cmake

if(MARKERFILL_PYTHON3)
  set(_fixture_dir ${CMAKE_CURRENT_BINARY_DIR}/python_fixtures)
  add_test(NAME protocol_python_fixtures
           COMMAND protocol_python_fixture_writer ${_fixture_dir})
  set_tests_properties(protocol_python_fixtures PROPERTIES FIXTURES_SETUP protocol_python)
  add_test(NAME protocol_python_client
           COMMAND ${MARKERFILL_PYTHON3} -B -m unittest -v test_markerfill_client
           WORKING_DIRECTORY ${_markerfill_repo}/clients/python)
  set_tests_properties(protocol_python_client PROPERTIES
    FIXTURES_REQUIRED protocol_python
    ENVIRONMENT "MARKERFILL_PROTOCOL_FIXTURE_DIR=${_fixture_dir};MARKERFILL_REQUIRE_FIXTURES=1"
    TIMEOUT 120)
else()
  message(STATUS "protocol: no python3 with numpy found; Python client test not added")
endif()
