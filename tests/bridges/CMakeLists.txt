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
                    LIBS markerfill::bridges markerfill::server markerfill::formats cppzmq)
target_include_directories(bridges_natnet_e2e_test PRIVATE ${CMAKE_SOURCE_DIR}/tests/server)
target_compile_definitions(bridges_natnet_e2e_test PRIVATE
                           MARKERFILL_PATH="$<TARGET_FILE:markerfill>")
add_dependencies(bridges_natnet_e2e_test markerfill)

# markerfill bridge osc with liblo's oscdump (liblo-tools) as the receiver; skipped without it.
markerfill_add_test(bridges_osc_test SOURCES bridge_osc_test.cpp
                                             ${CMAKE_SOURCE_DIR}/tests/server/test_support.cpp
                    LIBS markerfill::server markerfill::formats cppzmq)
target_include_directories(bridges_osc_test PRIVATE ${CMAKE_SOURCE_DIR}/tests/server)
target_compile_definitions(bridges_osc_test PRIVATE MARKERFILL_PATH="$<TARGET_FILE:markerfill>")
add_dependencies(bridges_osc_test markerfill)
