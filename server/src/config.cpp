#include "markerfill/server/config.hpp"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <variant>

#include "markerfill/engine/streaming_fill.hpp"
#include "markerfill/protocol/header.hpp"
#include "markerfill/redis/redis_client.hpp"
#include "markerfill/server/endpoint.hpp"

namespace markerfill::server {
namespace {

using Json = nlohmann::json;

std::optional<std::string> read_int(const Json& value, const std::string& key, std::int64_t lo,
                                    std::int64_t hi, std::int64_t& out) {
  if (!value.is_number_integer()) return key + ": expected an integer";
  // Unsigned values above INT64_MAX compare as out of range below.
  if (value.is_number_unsigned() && value.get<std::uint64_t>() > static_cast<std::uint64_t>(hi)) {
    return key + ": out of range";
  }
  const std::int64_t v = value.get<std::int64_t>();
  if (v < lo || v > hi) return key + ": out of range";
  out = v;
  return std::nullopt;
}

std::optional<std::string> read_number(const Json& value, const std::string& key, double& out) {
  if (!value.is_number()) return key + ": expected a number";
  out = value.get<double>();
  return std::nullopt;
}

std::optional<std::string> read_string(const Json& value, const std::string& key,
                                       std::string& out) {
  if (!value.is_string()) return key + ": expected a string";
  out = value.get<std::string>();
  return std::nullopt;
}

std::optional<std::string> apply_model_json(const Json& json, engine::ModelOptions& model) {
  if (!json.is_object()) return "model: expected an object";
  for (const auto& [key, value] : json.items()) {
    const std::string name = "model." + key;
    if (key == "tol") {
      if (auto e = read_number(value, name, model.tol)) return e;
    } else if (key == "rank") {
      if (value.is_null()) {
        model.rank.reset();
        continue;
      }
      std::int64_t rank = 0;
      if (auto e = read_int(value, name, 1, 100000, rank)) return e;
      model.rank = rank;
    } else if (key == "sigma_r") {
      if (auto e = read_number(value, name, model.sigma_r)) return e;
    } else {
      return "unknown key " + name;
    }
  }
  return std::nullopt;
}

constexpr std::int64_t max_frames = 1'000'000;
constexpr std::int64_t max_interval_ms = 24LL * 3600 * 1000;

}  // namespace

Expected<void, Error> validate(const Config& config) {
  if (config.input_endpoint.empty()) return Error{"input endpoint is empty"};
  if (config.output_endpoint.empty()) return Error{"output endpoint is empty"};
  const bool curve = !config.curve_key_file.empty() || !config.curve_allow_file.empty();
  if (curve && (config.curve_key_file.empty() || config.curve_allow_file.empty())) {
    return Error{"curve_key_file and curve_allow_file go together"};
  }
  for (const std::string* text : {&config.input_endpoint, &config.output_endpoint}) {
    const Expected<Endpoint, Error> parsed = parse_endpoint(*text);
    if (!parsed) return parsed.error();
    if (!curve && !config.insecure && !is_local_only(*parsed)) {
      return Error{
          "endpoint " + *text +
          " is reachable from other machines: enable CURVE (--curve-key, --curve-allow) or "
          "pass --insecure"};
    }
  }
  if (config.input_endpoint == config.output_endpoint &&
      config.input_endpoint.find('*') == std::string::npos) {
    return Error{"input and output endpoints are the same"};
  }
  if (config.lag_frames && (*config.lag_frames < 0 || *config.lag_frames > max_frames)) {
    return Error{"lag_frames must be in [0, 1000000]"};
  }
  if (config.warmup_frames && (*config.warmup_frames < 1 || *config.warmup_frames > max_frames)) {
    return Error{"warmup_frames must be in [1, 1000000]"};
  }
  if (!(config.lag_s >= 0.0 && config.lag_s <= 60.0)) return Error{"lag_s must be in [0, 60]"};
  if (!(config.model.tol > 0.0 && config.model.tol < 1.0))
    return Error{"model.tol must be in (0, 1)"};
  if (!(config.model.sigma_r > 0.0 && std::isfinite(config.model.sigma_r))) {
    return Error{"model.sigma_r must be finite and > 0"};
  }
  if (config.idle_timeout_ms < 1 || config.idle_timeout_ms > max_interval_ms) {
    return Error{"idle_timeout_ms must be in [1, 86400000]"};
  }
  if (config.metadata_interval_ms < 1 || config.metadata_interval_ms > max_interval_ms) {
    return Error{"metadata_interval_ms must be in [1, 86400000]"};
  }
  if (config.status_interval_ms < 1 || config.status_interval_ms > max_interval_ms) {
    return Error{"status_interval_ms must be in [1, 86400000]"};
  }
  constexpr std::size_t min_message = 64;
  // The decoder's hard ceiling; ZMQ_MAXMSGSIZE is set to twice the cap (see Daemon::bind).
  if (config.max_message_bytes < min_message ||
      config.max_message_bytes > protocol::default_max_message_bytes) {
    return Error{"max_message_bytes must be in [64, 16777216]"};
  }
  if (config.output_hwm && *config.output_hwm < 0) return Error{"output_hwm must be >= 0"};
  if (config.input_hwm < 0) return Error{"input_hwm must be >= 0"};
  if (config.max_streams < 1 || config.max_streams > 1'000'000) {
    return Error{"max_streams must be in [1, 1000000]"};
  }
  if (config.max_markers < 1 || config.max_markers > 100'000) {
    return Error{"max_markers must be in [1, 100000]"};
  }
  if (!(config.max_rate_hz > 0.0 && config.max_rate_hz <= 1e6)) {
    return Error{"max_rate_hz must be in (0, 1000000]"};
  }
  if (!(config.max_abs_position_mm > 0.0)) return Error{"max_abs_position_mm must be > 0"};
  if (!(config.max_marker_speed_m_s >= 0.0 && std::isfinite(config.max_marker_speed_m_s))) {
    return Error{"max_marker_speed_m_s must be finite and >= 0 (0 = off)"};
  }
  // Above max_message_bytes it changes nothing: the decoder refuses those messages first.
  if (config.max_metadata_bytes < 256) return Error{"max_metadata_bytes must be >= 256"};
  if (config.max_streams_per_peer < 1) return Error{"max_streams_per_peer must be >= 1"};
  if (!(config.max_stream_opens_per_s >= 0.0 && config.max_stream_opens_per_s <= 1e6)) {
    return Error{"max_stream_opens_per_s must be in [0, 1000000] (0 = no limit)"};
  }
  if (config.memory_budget_bytes < 0) return Error{"memory_budget_bytes must be >= 0 (0 = auto)"};
  if (config.output_queue_budget_bytes < 0) {
    return Error{"output_queue_budget_bytes must be >= 0 (0 = no total cap)"};
  }
  if (config.stream_release_ms < 1 || config.stream_release_ms > max_interval_ms) {
    return Error{"stream_release_ms must be in [1, 86400000]"};
  }
  if (!config.redis_url.empty()) {
    if (const auto url = redis::parse_redis_url(config.redis_url); !url) return url.error();
  }
  if (config.lease_ms < 50 || config.lease_ms > max_interval_ms) {
    return Error{"lease_ms must be in [50, 86400000]"};
  }
  if (config.redis_max_len < 1) return Error{"redis_max_len must be >= 1"};
  static const char* const levels[] = {"trace", "debug",    "info", "warn",
                                       "error", "critical", "off"};
  bool level_ok = false;
  for (const char* level : levels) level_ok = level_ok || config.log_level == level;
  if (!level_ok)
    return Error{"log_level must be one of trace, debug, info, warn, error, critical, off"};
  return {};
}

Expected<void, Error> apply_json(const nlohmann::json& json, Config& config) {
  if (!json.is_object()) return Error{"config: expected a JSON object"};
  for (const auto& [key, value] : json.items()) {
    std::optional<std::string> error;
    std::int64_t i = 0;
    if (key == "input_endpoint") {
      error = read_string(value, key, config.input_endpoint);
    } else if (key == "output_endpoint") {
      error = read_string(value, key, config.output_endpoint);
    } else if (key == "lag_frames" || key == "warmup_frames") {
      std::optional<std::int64_t>& field =
          key == "lag_frames" ? config.lag_frames : config.warmup_frames;
      if (value.is_null()) {
        field.reset();
      } else if (!(error = read_int(value, key, 0, max_frames, i))) {
        field = i;
      }
    } else if (key == "lag_s") {
      error = read_number(value, key, config.lag_s);
    } else if (key == "refit" || key == "never_block") {
      if (!value.is_boolean()) {
        error = key + ": expected true or false";
      } else {
        (key == "refit" ? config.refit : config.never_block) = value.get<bool>();
      }
    } else if (key == "model") {
      error = apply_model_json(value, config.model);
    } else if (key == "idle_timeout_ms") {
      error = read_int(value, key, 0, max_interval_ms, config.idle_timeout_ms);
    } else if (key == "metadata_interval_ms") {
      error = read_int(value, key, 0, max_interval_ms, config.metadata_interval_ms);
    } else if (key == "status_interval_ms") {
      error = read_int(value, key, 0, max_interval_ms, config.status_interval_ms);
    } else if (key == "max_message_bytes") {
      if (!(error = read_int(value, key, 0, std::numeric_limits<std::int64_t>::max(), i))) {
        config.max_message_bytes = static_cast<std::size_t>(i);
      }
    } else if (key == "output_hwm") {
      if (value.is_null()) {
        config.output_hwm.reset();
      } else if (!(error = read_int(value, key, 0, std::numeric_limits<int>::max(), i))) {
        config.output_hwm = static_cast<int>(i);
      }
    } else if (key == "input_hwm") {
      if (!(error = read_int(value, key, 0, std::numeric_limits<int>::max(), i))) {
        config.input_hwm = static_cast<int>(i);
      }
    } else if (key == "max_streams") {
      error = read_int(value, key, 0, 1'000'000, config.max_streams);
    } else if (key == "max_markers") {
      error = read_int(value, key, 0, 100'000, config.max_markers);
    } else if (key == "max_rate_hz") {
      error = read_number(value, key, config.max_rate_hz);
    } else if (key == "max_abs_position_mm") {
      error = read_number(value, key, config.max_abs_position_mm);
    } else if (key == "max_marker_speed_m_s") {
      error = read_number(value, key, config.max_marker_speed_m_s);
    } else if (key == "max_metadata_bytes") {
      error = read_int(value, key, 0, std::numeric_limits<std::int64_t>::max(),
                       config.max_metadata_bytes);
    } else if (key == "max_streams_per_peer") {
      error = read_int(value, key, 0, 1'000'000, config.max_streams_per_peer);
    } else if (key == "max_stream_opens_per_s") {
      error = read_number(value, key, config.max_stream_opens_per_s);
    } else if (key == "memory_budget_bytes") {
      error = read_int(value, key, 0, std::numeric_limits<std::int64_t>::max(),
                       config.memory_budget_bytes);
    } else if (key == "output_queue_budget_bytes") {
      error = read_int(value, key, 0, std::numeric_limits<std::int64_t>::max(),
                       config.output_queue_budget_bytes);
    } else if (key == "stream_release_ms") {
      error = read_int(value, key, 0, max_interval_ms, config.stream_release_ms);
    } else if (key == "curve_key_file") {
      error = read_string(value, key, config.curve_key_file);
    } else if (key == "curve_allow_file") {
      error = read_string(value, key, config.curve_allow_file);
    } else if (key == "insecure") {
      if (!value.is_boolean()) {
        error = key + ": expected true or false";
      } else {
        config.insecure = value.get<bool>();
      }
    } else if (key == "log_level") {
      error = read_string(value, key, config.log_level);
    } else if (key == "redis_url") {
      error = read_string(value, key, config.redis_url);
    } else if (key == "worker_name") {
      error = read_string(value, key, config.worker_name);
    } else if (key == "lease_ms") {
      error = read_int(value, key, 50, max_interval_ms, config.lease_ms);
    } else if (key == "redis_max_len") {
      error = read_int(value, key, 1, std::int64_t{1} << 40, config.redis_max_len);
    } else {
      error = "unknown key " + key;
    }
    if (error) return Error{*error};
  }
  return {};
}

Expected<void, Error> load_config_file(const std::string& path, Config& config) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error{"cannot read config file " + path};
  std::ostringstream text;
  text << in.rdbuf();
  // Keys seen so far in each open object; a repeated key would silently override the first.
  std::vector<std::vector<std::string>> open_objects;
  std::optional<std::string> duplicate;
  const Json::parser_callback_t check_keys = [&](int /*depth*/, Json::parse_event_t event,
                                                 Json& parsed) {
    if (event == Json::parse_event_t::object_start) {
      open_objects.emplace_back();
    } else if (event == Json::parse_event_t::object_end) {
      if (!open_objects.empty()) open_objects.pop_back();
    } else if (event == Json::parse_event_t::key && !open_objects.empty() && parsed.is_string()) {
      const std::string key = parsed.get<std::string>();
      std::vector<std::string>& keys = open_objects.back();
      if (std::find(keys.begin(), keys.end(), key) != keys.end()) {
        if (!duplicate) duplicate = key;
      } else {
        keys.push_back(key);
      }
    }
    return true;
  };
  const Json json = Json::parse(text.str(), check_keys, /*allow_exceptions=*/false,
                                /*ignore_comments=*/false);
  if (json.is_discarded()) return Error{path + ": not valid JSON"};
  if (duplicate) return Error{path + ": duplicate key " + *duplicate};
  if (const auto error = apply_json(json, config); !error)
    return Error{path + ": " + error.error().message};
  return {};
}

engine::StreamingOptions stream_options(const Config& config, double rate_hz) {
  engine::StreamSettings settings;
  settings.rate_hz = rate_hz;
  settings.lag_s = config.lag_s;
  settings.lag_frames = config.lag_frames;
  settings.warmup_frames = config.warmup_frames;
  settings.refit = config.refit;
  settings.model = config.model;
  settings.model_rank_given =
      config.model.rank.has_value() || config.model.tol != engine::ModelOptions{}.tol;
  settings.never_block = config.never_block;
  return engine::stream_settings(settings);
}

int output_hwm_messages(const Config& config) {
  if (config.output_hwm) return *config.output_hwm;
  const engine::StreamingOptions options = stream_options(config, config.max_rate_hz);
  const double frames =
      static_cast<double>(options.warmup_frames + options.lag_frames) + config.max_rate_hz * 1.0;
  constexpr double frame_topics = 2.0;  // live and smoothed on one subscriber's pipe
  constexpr double most = 1 << 30;
  return static_cast<int>(std::min(most, std::ceil(frame_topics * frames)));
}

CommandLine parse_command_line(int argc, const char* const* argv) {
  CommandLine result;
  CLI::App app{"markerfilld: live gap filling of motion-capture marker streams", "markerfilld"};
  app.set_version_flag("--version", "markerfilld " MARKERFILL_VERSION);
  std::optional<std::string> config_path;
  std::optional<std::string> input;
  std::optional<std::string> output;
  std::optional<std::int64_t> lag;
  std::optional<std::int64_t> warmup;
  std::optional<double> lag_s;
  std::optional<std::int64_t> idle_timeout_ms;
  std::optional<std::int64_t> metadata_interval_ms;
  std::optional<std::int64_t> status_interval_ms;
  std::optional<std::int64_t> max_message_bytes;
  std::optional<int> output_hwm;
  std::optional<int> input_hwm;
  std::optional<std::int64_t> max_streams;
  std::optional<std::int64_t> max_markers;
  std::optional<double> max_abs_position_mm;
  std::optional<std::string> log_level;
  std::optional<double> max_marker_speed_m_s;
  std::optional<std::int64_t> max_metadata_bytes;
  std::optional<std::int64_t> max_streams_per_peer;
  std::optional<double> max_stream_opens_per_s;
  std::optional<std::int64_t> memory_budget_bytes;
  std::optional<std::int64_t> output_queue_budget_bytes;
  std::optional<std::int64_t> stream_release_ms;
  std::optional<std::string> curve_key_file;
  std::optional<std::string> curve_allow_file;
  bool insecure = false;
  std::optional<std::string> redis_url;
  std::optional<std::string> worker_name;
  std::optional<std::int64_t> lease_ms;
  std::optional<std::int64_t> redis_max_len;
  std::optional<double> tol;
  std::optional<std::int64_t> rank;
  std::optional<double> sigma_r;
  bool no_refit = false;
  bool wait_for_fits = false;

  app.add_option("--config", config_path, "JSON config file (flags override it)");
  app.add_flag("--check-config", result.check_config, "Validate the configuration and exit");
  app.add_option("--input", input, "Input endpoint to bind (PULL), e.g. tcp://127.0.0.1:5555");
  app.add_option("--output", output, "Output endpoint to bind (XPUB), e.g. tcp://127.0.0.1:5556");
  app.add_option("--lag", lag, "Fixed lag of the smoothed output, frames (default 0.25 s)");
  app.add_option("--warmup", warmup, "Frames before the first model (default 2 s)");
  app.add_option("--lag-s", lag_s, "Fixed lag in seconds when --lag is absent");
  app.add_flag("--no-refit", no_refit, "Keep the first model (no periodic refits)");
  app.add_flag("--wait-for-fits", wait_for_fits,
               "Hold the frames until a fit due at its swap frame is done (never_block off): "
               "output equals fill --lag whatever the input rate");
  app.add_option("--tol", tol, "Rank rule tolerance of the subspace model");
  app.add_option("--rank", rank, "Fixed subspace rank");
  app.add_option("--sigma-r", sigma_r, "Measurement noise variance, mm^2");
  app.add_option("--idle-timeout-ms", idle_timeout_ms, "Flush a stream idle this long");
  app.add_option("--metadata-interval-ms", metadata_interval_ms, "Metadata republish period");
  app.add_option("--status-interval-ms", status_interval_ms, "Status publish period");
  app.add_option("--max-message-bytes", max_message_bytes, "Largest accepted input message");
  app.add_option("--output-hwm", output_hwm,
                 "Output high-water mark per subscriber, messages (0 = none; default: sized from "
                 "max_rate_hz and the warm-up)");
  app.add_option("--input-hwm", input_hwm, "Input high-water mark, messages (0 = none)");
  app.add_option("--max-streams", max_streams, "Most streams served at once");
  app.add_option("--max-markers", max_markers, "Most markers per stream");
  app.add_option("--max-abs-position-mm", max_abs_position_mm,
                 "Input coordinates beyond this magnitude are rejected");
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error, critical, off");
  app.add_option("--max-marker-speed-m-s", max_marker_speed_m_s,
                 "Faster marker jumps are rejected as outliers (0 = off; default 50)");
  app.add_option("--max-metadata-bytes", max_metadata_bytes, "Largest metadata message");
  app.add_option("--max-streams-per-peer", max_streams_per_peer,
                 "Most streams one producer (CURVE key, else address) may hold");
  app.add_option("--max-stream-opens-per-s", max_stream_opens_per_s,
                 "Stream openings one producer may make per second (0 = no limit; default 10)");
  app.add_option("--output-queue-budget-bytes", output_queue_budget_bytes,
                 "Total output queue of stalled subscribers, bytes; past it the largest is cut");
  app.add_option("--memory-budget-bytes", memory_budget_bytes,
                 "Estimated model memory of all streams (0 = half the physical memory)");
  app.add_option("--stream-release-ms", stream_release_ms,
                 "Free a stream's slot after this long without input");
  app.add_option("--curve-key", curve_key_file,
                 "CURVE: the daemon's secret key file (markerfill keygen NAME writes NAME.key)");
  app.add_option("--curve-allow", curve_allow_file,
                 "CURVE: authorised client public keys, one Z85 key per line");
  app.add_flag("--insecure", insecure, "Allow a non-loopback bind without CURVE");
  app.add_option("--redis", redis_url,
                 "Be a worker of the fleet on this Redis, redis://HOST:PORT (docs/fleet.md)");
  app.add_option("--worker-name", worker_name, "Fleet worker name (default host-pid-random)");
  app.add_option("--lease-ms", lease_ms, "Fleet: lease of a stream, ms (default 500)");
  app.add_option("--redis-max-len", redis_max_len,
                 "Fleet: MAXLEN ~ of the output streams, entries (default 144000)");

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    result.exit_code = 0;
    result.message = app.help();
    return result;
  } catch (const CLI::CallForVersion& version) {
    result.exit_code = 0;
    result.message = version.what();
    return result;
  } catch (const CLI::ParseError& error) {
    result.exit_code = 2;
    result.message = std::string("markerfilld: ") + error.what();
    return result;
  }

  Config& config = result.config;
  if (config_path) {
    if (const auto error = load_config_file(*config_path, config); !error) {
      result.exit_code = 2;
      result.message = "markerfilld: " + error.error().message;
      return result;
    }
  }
  if (input) config.input_endpoint = *input;
  if (output) config.output_endpoint = *output;
  if (lag) config.lag_frames = *lag;
  if (warmup) config.warmup_frames = *warmup;
  if (lag_s) config.lag_s = *lag_s;
  if (no_refit) config.refit = false;
  if (wait_for_fits) config.never_block = false;
  if (tol) config.model.tol = *tol;
  if (rank) {
    if (*rank < 1) {
      result.exit_code = 2;
      result.message = "markerfilld: --rank must be >= 1";
      return result;
    }
    config.model.rank = *rank;
  }
  if (sigma_r) config.model.sigma_r = *sigma_r;
  if (idle_timeout_ms) config.idle_timeout_ms = *idle_timeout_ms;
  if (metadata_interval_ms) config.metadata_interval_ms = *metadata_interval_ms;
  if (status_interval_ms) config.status_interval_ms = *status_interval_ms;
  if (max_message_bytes) {
    config.max_message_bytes =
        *max_message_bytes < 0 ? 0 : static_cast<std::size_t>(*max_message_bytes);
  }
  if (output_hwm) config.output_hwm = *output_hwm;
  if (input_hwm) config.input_hwm = *input_hwm;
  if (max_streams) config.max_streams = *max_streams;
  if (max_markers) config.max_markers = *max_markers;
  if (max_abs_position_mm) config.max_abs_position_mm = *max_abs_position_mm;
  if (log_level) config.log_level = *log_level;
  if (max_marker_speed_m_s) config.max_marker_speed_m_s = *max_marker_speed_m_s;
  if (max_metadata_bytes) config.max_metadata_bytes = *max_metadata_bytes;
  if (max_streams_per_peer) config.max_streams_per_peer = *max_streams_per_peer;
  if (max_stream_opens_per_s) config.max_stream_opens_per_s = *max_stream_opens_per_s;
  if (memory_budget_bytes) config.memory_budget_bytes = *memory_budget_bytes;
  if (output_queue_budget_bytes) config.output_queue_budget_bytes = *output_queue_budget_bytes;
  if (stream_release_ms) config.stream_release_ms = *stream_release_ms;
  if (curve_key_file) config.curve_key_file = *curve_key_file;
  if (curve_allow_file) config.curve_allow_file = *curve_allow_file;
  if (insecure) config.insecure = true;
  if (redis_url) config.redis_url = *redis_url;
  if (worker_name) config.worker_name = *worker_name;
  if (lease_ms) config.lease_ms = *lease_ms;
  if (redis_max_len) config.redis_max_len = *redis_max_len;

  if (const auto error = validate(config); !error) {
    result.exit_code = 2;
    result.message = "markerfilld: invalid configuration: " + error.error().message;
    return result;
  }
  if (result.check_config) {
    result.exit_code = 0;
    result.message = "markerfilld: configuration OK";
  }
  return result;
}

}  // namespace markerfill::server
