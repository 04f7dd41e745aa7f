#pragma once

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "markerfill/common/expected.hpp"
#include "markerfill/engine/streaming_filler.hpp"

namespace markerfill::server {

// Everything markerfilld can be told, from a JSON file (keys as the field names) and/or the
// command line (flags `--field-name`). Defaults are the ones documented in the README.
struct Config {
  std::string input_endpoint = "tcp://127.0.0.1:5555";   // PULL; producers connect and PUSH
  std::string output_endpoint = "tcp://127.0.0.1:5556";  // XPUB; subscribers connect and SUB

  // Absent: from each stream's rate via engine::streaming_defaults(rate_hz, lag_s).
  std::optional<std::int64_t> lag_frames;
  std::optional<std::int64_t> warmup_frames;
  double lag_s = 0.25;         // used when lag_frames is absent
  bool refit = true;           // keep refitting the model (engine::streaming_defaults schedule)
  engine::ModelOptions model;  // tol, rank, sigma_r (mm²) of the subspace model
  // A fit not done at its swap frame postpones the swap (counted as a late swap, the model
  // schedule in the status says which version served which frames) instead of holding the
  // frames: engine::StreamingOptions::never_block. false: wait, as `fill --lag` computes.
  bool never_block = true;

  std::int64_t idle_timeout_ms = 1000;       // pending smoothed frames go out after this idle
  std::int64_t metadata_interval_ms = 1000;  // periodic <stream>/meta republication
  std::int64_t status_interval_ms = 1000;    // periodic <stream>/status and $daemon/status
  std::size_t max_message_bytes = std::size_t{4} << 20;  // input cap (decoder and ZMQ_MAXMSGSIZE)
  // ZMQ_SNDHWM of the XPUB socket, messages per subscriber pipe; 0 = none (unbounded memory
  // for a stalled subscriber). Absent: output_hwm_messages() sizes it from max_rate_hz and the
  // warm-up, so a subscriber that keeps up loses nothing (README "Delivery").
  std::optional<int> output_hwm;
  int input_hwm = 10000;           // ZMQ_RCVHWM of the PULL socket
  std::int64_t max_streams = 256;  // metadata for more streams is rejected (too_many_streams)
  // Bounds on what one stream's metadata may ask for (memory: the refit statistics hold a
  // (3·markers)² matrix, the warm-up buffer 2 s of frames): rejected as too_many_markers /
  // rate_too_high.
  std::int64_t max_markers = 512;
  double max_rate_hz = 2000.0;
  // Input coordinates with a magnitude above this are implausible (input_rejected).
  double max_abs_position_mm = 1.0e6;
  // A marker moving faster than this between its accepted samples is an outlier
  // (input_rejected, implausible_jump; see InputPlausibility); 0 = no jump test.
  double max_marker_speed_m_s = 50.0;
  // Resource bounds (see AdmissionControl): metadata messages above max_metadata_bytes are
  // rejected (metadata_too_large); one peer (CURVE key, else address) may hold at most
  // max_streams_per_peer streams; the streams' estimated model memory stays within
  // memory_budget_bytes (0 = half the machine's physical memory); a stream with no input for
  // stream_release_ms is flushed and its slot freed (end-of-stream frees it at once).
  std::int64_t max_metadata_bytes = 64 * 1024;
  std::int64_t max_streams_per_peer = 64;
  // Stream openings (metadata that needs a new filler: a new stream, a new run, another marker
  // set) one peer may make per second, as many at once; more are rejected stream_open_rate.
  // 0 = no limit.
  double max_stream_opens_per_s = 10.0;
  std::int64_t memory_budget_bytes = 0;
  // Total bytes stalled subscribers may hold in their output queues (estimated per peer, see
  // XpubSink); past it the subscriber holding the most is disconnected (counted, logged).
  // 0 = no total cap (each still bounded by output_hwm).
  std::int64_t output_queue_budget_bytes = std::int64_t{256} << 20;
  std::int64_t stream_release_ms = 30'000;
  // CURVE (see CurveServer): the daemon's secret key file and the authorised client public
  // keys, one per line; both or neither. Without them a non-loopback bind needs `insecure`.
  std::string curve_key_file;
  std::string curve_allow_file;
  bool insecure = false;
  // Fleet mode (docs/fleet.md): redis://HOST:PORT makes this daemon a worker on Redis Streams
  // instead of binding the ZeroMQ endpoints. Its name in the fleet ("" = host-pid-random), the
  // lease of a stream (another worker takes it this long after we die) and the MAXLEN ~ of
  // the output streams (default 10 min at 240 Hz).
  std::string redis_url;
  std::string worker_name;
  std::int64_t lease_ms = 500;
  std::int64_t redis_max_len = 144'000;
  std::string log_level = "info";  // trace, debug, info, warn, error, critical, off
  bool handle_signals = true;      // SIGINT/SIGTERM stop the daemon (off for in-process tests)
};

// One line saying what is wrong, or std::nullopt when the configuration is usable.
[[nodiscard]] Expected<void, Error> validate(const Config& config);

// Applies the keys of a JSON object onto `config`; unknown keys and wrong types are errors.
[[nodiscard]] Expected<void, Error> apply_json(const nlohmann::json& json, Config& config);

// Reads a JSON config file onto `config`.
[[nodiscard]] Expected<void, Error> load_config_file(const std::string& path, Config& config);

// The streaming settings of a stream of the given rate under this configuration. Both the
// daemon and the tests that check it build their StreamingFiller from this.
[[nodiscard]] engine::StreamingOptions stream_options(const Config& config, double rate_hz);

// The XPUB high-water mark in effect: output_hwm when set, else room for both frame topics of a
// stream at max_rate_hz over its warm-up (the smoothed frames held during warm-up may leave in
// one burst when the first model arrives), its lag and one more second of scheduling slack.
[[nodiscard]] int output_hwm_messages(const Config& config);

// The result of parsing markerfilld's command line.
struct CommandLine {
  Config config;
  bool check_config = false;     // --check-config: validate, print nothing else, exit
  std::optional<int> exit_code;  // set when parsing already decided (help, error)
  std::string message;           // what to print for exit_code (stdout for 0, stderr else)
};

// Defaults, then --config FILE, then the other flags. A bad file or value gives exit code 2.
[[nodiscard]] CommandLine parse_command_line(int argc, const char* const* argv);

}  // namespace markerfill::server
