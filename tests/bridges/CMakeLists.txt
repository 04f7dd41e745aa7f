# Tests for bridges/: NatNet decoder golden tests (bundled packets; the recorded session in
# ../shared/data/natnet when present) and the bridge commands over loopback.
markerfill_add_test(bridges_natnet_decoder_test
                    SOURCES natnet_decoder_test.cpp pcapng_reader.cpp LIBS markerfill::bridges)

# markerfill bridge natnet against a real in-process markerfilld and a NatNet server stand-in
# that plays the recorded session (../shared/data/natnet; skipped when absent).
find_package(cppzmq REQUIRED)
markerfill_add_test(bridges_natnet_e2e_test
                    SOURCES bridge_natnet_e2e_test.cpp pcapng_reader.cpp
                            ${CMAKE_SOURCE_DIR}/tests/server/test_support.cpp
                    LIBS markerfill::bridges markerfill::server markerfill::formats
                         markerfill_test_child_process cppzmq)
target_include_directories(bridges_natnet_e2e_test PRIVATE ${CMAKE_SOURCE_DIR}/tests/server)
target_compile_definitions(bridges_natnet_e2e_test PRIVATE
                           MARKERFILL_PATH="$<TARGET_FILE:markerfill>")
add_dependencies(bridges_natnet_e2e_test markerfill)

# markerfill bridge osc with liblo's oscdump (liblo-tools) as the receiver; skipped without it.
markerfill_add_test(bridges_osc_test SOURCES bridge_osc_test.cpp
                                             ${CMAKE_SOURCE_DIR}/tests/server/test_support.cpp
                    LIBS markerfill::server markerfill::formats markerfill_test_child_process cppzmq)
target_include_directories(bridges_osc_test PRIVATE ${CMAKE_SOURCE_DIR}/tests/server)
target_compile_definitions(bridges_osc_test PRIVATE MARKERFILL_PATH="$<TARGET_FILE:markerfill>")
add_dependencies(bridges_osc_test markerfill)

# A capture system's clock as our capture time (NatNet and QTM bridges).
markerfill_add_test(bridges_source_clock_test SOURCES source_clock_test.cpp
                    LIBS markerfill::bridges)

# Qualisys RT codec: golden byte layouts from the protocol description, round-trip properties.
markerfill_add_test(bridges_qtm_protocol_test SOURCES qtm_protocol_test.cpp
                    LIBS markerfill::bridges)

# markerfill serve qtm with Qualisys' own clients: the C++ RT SDK, built here from
# ../shared/peers/qualisys_cpp_sdk when present (never copied into the repository), and the
# Python qtm_rt package run from ../shared/peers/qualisys_python_sdk. Skipped when absent.
set(MARKERFILL_SHARED_PEERS_DIR "${CMAKE_SOURCE_DIR}/../shared/peers")
set(qtm_sdk_client_path "")
set(qtm_sdk_dir "${MARKERFILL_SHARED_PEERS_DIR}/qualisys_cpp_sdk")
if(EXISTS "${qtm_sdk_dir}/RTProtocol.cpp")
  # The SDK's sources compiled as they are (its own CMakeLists would add install rules).
  add_library(qualisys_cpp_sdk_for_tests STATIC
              ${qtm_sdk_dir}/Network.cpp ${qtm_sdk_dir}/RTPacket.cpp ${qtm_sdk_dir}/RTProtocol.cpp
              ${qtm_sdk_dir}/Settings.cpp ${qtm_sdk_dir}/Serializer.cpp
              ${qtm_sdk_dir}/Deserializer.cpp ${qtm_sdk_dir}/SettingsDeserializer.cpp
              ${qtm_sdk_dir}/SettingsSerializer.cpp ${qtm_sdk_dir}/External/tinyxml2/tinyxml2.cpp)
  target_include_directories(qualisys_cpp_sdk_for_tests SYSTEM PUBLIC ${qtm_sdk_dir}
                             PRIVATE ${qtm_sdk_dir}/External/tinyxml2)
  target_compile_options(qualisys_cpp_sdk_for_tests PRIVATE -w)
  add_executable(qtm_sdk_client qtm_sdk_client.cpp)
  target_link_libraries(qtm_sdk_client PRIVATE qualisys_cpp_sdk_for_tests)
  set(qtm_sdk_client_path "$<TARGET_FILE:qtm_sdk_client>")
endif()
markerfill_add_test(bridges_serve_qtm_test
                    SOURCES serve_qtm_test.cpp ${CMAKE_SOURCE_DIR}/tests/server/test_support.cpp
                    LIBS markerfill::bridges markerfill::server markerfill::formats
                         markerfill_test_child_process cppzmq)
target_include_directories(bridges_serve_qtm_test PRIVATE ${CMAKE_SOURCE_DIR}/tests/server)
target_compile_definitions(bridges_serve_qtm_test PRIVATE
                           MARKERFILL_PATH="$<TARGET_FILE:markerfill>"
                           MARKERFILL_SHARED_PEERS_DIR="${MARKERFILL_SHARED_PEERS_DIR}"
                           QTM_SDK_CLIENT_PATH="${qtm_sdk_client_path}"
                           QTM_PYTHON_CLIENT_PATH="${CMAKE_CURRENT_SOURCE_DIR}/qtm_python_client.py")
add_dependencies(bridges_serve_qtm_test markerfill)
if(TARGET qtm_sdk_client)
  add_dependencies(bridges_serve_qtm_test qtm_sdk_client)
endif()

# The QTM RT server behind serve qtm, in process over loopback: slow clients, stream rates.
markerfill_add_test(bridges_qtm_server_test SOURCES qtm_server_test.cpp LIBS markerfill_cli)
