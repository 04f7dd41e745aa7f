# Speed benchmarks: Google Benchmark programs and a printed harness (not run by ctest).
find_package(benchmark REQUIRED)

add_library(markerfill_bench_data STATIC bench_data.cpp)
target_include_directories(markerfill_bench_data PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(markerfill_bench_data PUBLIC markerfill::engine markerfill::formats)
target_compile_definitions(markerfill_bench_data PRIVATE
  MARKERFILL_TEST_DATA_DIR="${MARKERFILL_TEST_DATA_DIR}"
  MARKERFILL_SHARED_DATA_DIR="${markerfill_SOURCE_DIR}/../shared/data")
markerfill_configure_target(markerfill_bench_data)

# Engine step: StreamingFiller::push (filter + fixed-lag smoother), frames per second.
add_executable(markerfill_bench_streaming streaming_bench.cpp)
target_link_libraries(markerfill_bench_streaming PRIVATE markerfill_bench_data benchmark::benchmark)
markerfill_configure_target(markerfill_bench_streaming)

# Offline fill of a long trial: wall time and peak memory (a printed harness).
add_executable(markerfill_bench_offline offline_bench.cpp)
target_link_libraries(markerfill_bench_offline PRIVATE markerfill_bench_data)
markerfill_configure_target(markerfill_bench_offline)

# Cost of the exemplar predictor per gap frame on the complete recordings.
add_executable(markerfill_bench_exemplar exemplar_bench.cpp)
target_link_libraries(markerfill_bench_exemplar PRIVATE markerfill_bench_data)
markerfill_configure_target(markerfill_bench_exemplar)

# Streaming accuracy on late gaps (stream vs offline smoother vs linear), a printed harness.
add_executable(markerfill_bench_streaming_accuracy streaming_accuracy.cpp)
target_link_libraries(markerfill_bench_streaming_accuracy PRIVATE markerfill::engine markerfill::formats)
markerfill_configure_target(markerfill_bench_streaming_accuracy)

# markerfilld end to end over loopback TCP (in-process Daemon): throughput, loss, latency.
add_library(markerfill_bench_daemon_harness STATIC daemon_harness.cpp)
target_include_directories(markerfill_bench_daemon_harness PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(markerfill_bench_daemon_harness PUBLIC markerfill::server markerfill_bench_data)
markerfill_configure_target(markerfill_bench_daemon_harness)

add_executable(markerfill_bench_daemon daemon_bench.cpp)
target_link_libraries(markerfill_bench_daemon PRIVATE markerfill_bench_daemon_harness)
markerfill_configure_target(markerfill_bench_daemon)

# Soak: >= 10^6 frames through the daemon, resident memory at intervals.
add_executable(markerfill_bench_daemon_soak daemon_soak.cpp)
target_link_libraries(markerfill_bench_daemon_soak PRIVATE markerfill_bench_daemon_harness)
markerfill_configure_target(markerfill_bench_daemon_soak)

# Model fits: the streaming first fit and a refit, wall time per fit.
add_executable(markerfill_bench_fit fit_bench.cpp)
target_link_libraries(markerfill_bench_fit PRIVATE markerfill_bench_data benchmark::benchmark)
markerfill_configure_target(markerfill_bench_fit)

# Memory estimate of `markerfill fill` (app/src/fill_limits) against the binary's measured
# peak resident memory on generated trials of 50..3000 markers (a printed harness).
add_executable(markerfill_bench_fill_memory fill_memory_bench.cpp)
target_link_libraries(markerfill_bench_fill_memory PRIVATE markerfill::app)
target_compile_definitions(markerfill_bench_fill_memory PRIVATE
  MARKERFILL_PATH="$<TARGET_FILE:markerfill>"
  MARKERFILL_GEN_WIDE_CSV="${markerfill_SOURCE_DIR}/scripts/gen-wide-csv")
markerfill_configure_target(markerfill_bench_fill_memory)
add_dependencies(markerfill_bench_fill_memory markerfill)

# markerfilld --redis (one worker) beside markerfilld over ZeroMQ, 1/10/50 streams at 240 Hz.
add_executable(markerfill_bench_fleet fleet_bench.cpp)
target_link_libraries(markerfill_bench_fleet PRIVATE markerfill_bench_data markerfill::protocol
                                                     markerfill::redis markerfill::server
                                                     markerfill_test_child_process)
target_compile_definitions(markerfill_bench_fleet PRIVATE MARKERFILLD_PATH="$<TARGET_FILE:markerfilld>")
add_dependencies(markerfill_bench_fleet markerfilld)
markerfill_configure_target(markerfill_bench_fleet)

# Per-stream memory estimate of markerfilld (AdmissionControl::estimate_stream_bytes) against
# the real daemon's resident memory growth per stream, 50..512 markers (a printed harness).
find_package(cppzmq REQUIRED)
add_executable(markerfill_bench_daemon_memory daemon_memory_bench.cpp)
target_link_libraries(markerfill_bench_daemon_memory PRIVATE markerfill::server cppzmq
                                                             markerfill_test_child_process)
target_compile_definitions(markerfill_bench_daemon_memory PRIVATE
  MARKERFILLD_PATH="$<TARGET_FILE:markerfilld>")
markerfill_configure_target(markerfill_bench_daemon_memory)
add_dependencies(markerfill_bench_daemon_memory markerfilld)
