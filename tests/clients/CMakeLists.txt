# Tests for clients/.
markerfill_add_test(clients_evaluate_test SOURCES evaluate_test.cpp LIBS markerfill_cli)
# fill on C3D input, judged by the test-only reader in tests/formats.
markerfill_add_test(clients_fill_c3d_test SOURCES fill_c3d_test.cpp LIBS markerfill_cli)
target_include_directories(clients_fill_c3d_test PRIVATE ${CMAKE_SOURCE_DIR}/tests/formats)
# fill --batch: exit codes and the shard from the environment, over real files.
markerfill_add_test(clients_fill_batch_test SOURCES fill_batch_test.cpp LIBS markerfill_cli)

# The progress line on a pseudo-terminal (its thread; under TSan too).
markerfill_add_test(clients_progress_test SOURCES progress_test.cpp LIBS markerfill_cli)

# markerfill replay / record / tail against real loopback sockets.
find_package(cppzmq REQUIRED)
foreach(name stream_occlusion stream_replay stream_record stream_tail)
  markerfill_add_test(clients_${name}_test SOURCES ${name}_test.cpp LIBS markerfill_cli cppzmq)
endforeach()

# End to end: replay -> markerfilld -> record, compared with `markerfill fill --lag --warmup`.
# Skipped (exit 77) when the daemon target does not exist.
if(TARGET markerfilld)
  set(MARKERFILL_E2E_DAEMON $<TARGET_FILE:markerfilld>)
else()
  set(MARKERFILL_E2E_DAEMON "not-built")
endif()
add_test(NAME clients_e2e_replay_record
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/e2e_replay_record.sh $<TARGET_FILE:markerfill>
                 ${MARKERFILL_E2E_DAEMON}
                 ${MARKERFILL_TEST_DATA_DIR}/ktk_derrick_tennis-serve-nan.c3d
                 ${CMAKE_CURRENT_BINARY_DIR}/e2e_replay_record)
set_tests_properties(clients_e2e_replay_record PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)

# Daemon, recorder and replay started at once: the recorder must get every frame.
add_test(NAME clients_e2e_start_together
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/e2e_start_together.sh $<TARGET_FILE:markerfill>
                 ${MARKERFILL_E2E_DAEMON}
                 ${MARKERFILL_TEST_DATA_DIR}/ktk_derrick_tennis-serve-nan.c3d 1092
                 ${CMAKE_CURRENT_BINARY_DIR}/e2e_start_together)
set_tests_properties(clients_e2e_start_together PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300
                     LABELS faults)

# markerfill view: the binary message encoding, the HTTP / WebSocket server over loopback, and
# the page in headless Chromium against a real daemon (skipped, exit 77, without Chromium,
# node or puppeteer-core).
foreach(name view_wire view_runs view_server)
  markerfill_add_test(clients_${name}_test SOURCES ${name}_test.cpp LIBS markerfill_cli)
endforeach()
find_program(MARKERFILL_NODE node)
if(MARKERFILL_NODE)
  add_test(NAME clients_view_browser
           COMMAND ${MARKERFILL_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/view_browser_test.mjs
                   $<TARGET_FILE:markerfill> ${MARKERFILL_E2E_DAEMON}
                   ${MARKERFILL_TEST_DATA_DIR}/ktk_derrick_tennis-serve.c3d
                   ${PROJECT_SOURCE_DIR}/clients/web ${CMAKE_CURRENT_BINARY_DIR}/view_browser)
  set_tests_properties(clients_view_browser PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 180
                       LABELS browser)
  # The page's sticks (clients/web/sticks.js) on random rigid bodies; node only, no browser.
  add_test(NAME clients_view_sticks
           COMMAND ${MARKERFILL_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/view_sticks_test.mjs
                   ${PROJECT_SOURCE_DIR}/clients/web)
endif()
# Progress lines of fill (offline), replay and record on a pseudo-terminal, none when piped or
# with -q (python3's pty; replay / record skipped, exit 77, without the daemon).
find_program(MARKERFILL_PYTHON3_TTY python3)
if(MARKERFILL_PYTHON3_TTY)
  add_test(NAME clients_progress_tty
           COMMAND ${MARKERFILL_PYTHON3_TTY} -B ${CMAKE_CURRENT_SOURCE_DIR}/progress_tty_test.py
                   $<TARGET_FILE:markerfill> ${MARKERFILL_E2E_DAEMON}
                   ${MARKERFILL_TEST_DATA_DIR}/ktk_derrick_tennis-serve.c3d
                   ${CMAKE_CURRENT_BINARY_DIR}/progress_tty)
  set_tests_properties(clients_progress_tty PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 240)
endif()
# Delivery with default daemon settings: a 1 000 Hz, 50-marker replay reaches a live and a
# smoothed recorder without a lost frame (warm-up burst included).
add_test(NAME clients_e2e_delivery
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/e2e_delivery.sh $<TARGET_FILE:markerfill>
                 ${MARKERFILL_E2E_DAEMON} ${CMAKE_CURRENT_BINARY_DIR}/e2e_delivery)
set_tests_properties(clients_e2e_delivery PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
