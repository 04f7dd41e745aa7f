#include "markerfill/server/config.hpp"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

#include "markerfill/engine/streaming_fill.hpp"
#include "markerfill/protocol/header.hpp"

namespace markerfill::server {
namespace {

using Json = nlohmann::json;

std::optional<std::string> read_int(const Json& value, const std::string& key, std::int64_t lo,
                                    std::int64_t hi, std::int64_t& out) {
  if (!value.is_number_integer()) return key + ": expected an integer";
  // Unsigned values above INT64_MAX compare as out of range below.
  if (value.is_number_unsigned() &&
      value.get<std::uint64_t>() > static_cast<std::uint64_t>(hi)) {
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

std::optional<std::string> validate(const Config& config) {
  if (config.input_endpoint.empty()) return "input endpoint is empty";
  if (config.output_endpoint.empty()) return "output endpoint is empty";
  if (config.input_endpoint == config.output_endpoint &&
      config.input_endpoint.find('*') == std::string::npos) {
    return "input and output endpoints are the same";
  }
  if (config.lag_frames && (*config.lag_frames < 0 || *config.lag_frames > max_frames)) {
    return "lag_frames must be in [0, 1000000]";
  }
  if (config.warmup_frames && (*config.warmup_frames < 1 || *config.warmup_frames > max_frames)) {
    return "warmup_frames must be in [1, 1000000]";
  }
  if (!(config.lag_s >= 0.0 && config.lag_s <= 60.0)) return "lag_s must be in [0, 60]";
  if (!(config.model.tol > 0.0 && config.model.tol < 1.0)) return "model.tol must be in (0, 1)";
  if (!(config.model.sigma_r > 0.0 && std::isfinite(config.model.sigma_r))) {
    return "model.sigma_r must be finite and > 0";
  }
  if (config.idle_timeout_ms < 1 || config.idle_timeout_ms > max_interval_ms) {
    return "idle_timeout_ms must be in [1, 86400000]";
  }
  if (config.metadata_interval_ms < 1 || config.metadata_interval_ms > max_interval_ms) {
    return "metadata_interval_ms must be in [1, 86400000]";
  }
  if (config.status_interval_ms < 1 || config.status_interval_ms > max_interval_ms) {
    return "status_interval_ms must be in [1, 86400000]";
  }
  constexpr std::size_t min_message = 64;
  // The decoder's hard ceiling; ZMQ_MAXMSGSIZE is set to twice the cap (see Daemon::bind).
  if (config.max_message_bytes < min_message ||
      config.max_message_bytes > protocol::default_max_message_bytes) {
    return "max_message_bytes must be in [64, 16777216]";
  }
  if (config.output_hwm && *config.output_hwm < 0) return "output_hwm must be >= 0";
  if (config.input_hwm < 0) return "input_hwm must be >= 0";
  if (config.max_streams < 1 || config.max_streams > 1'000'000) {
    return "max_streams must be in [1, 1000000]";
  }
  if (config.max_markers < 1 || config.max_markers > 100'000) {
    return "max_markers must be in [1, 100000]";
  }
  if (!(config.max_rate_hz > 0.0 && config.max_rate_hz <= 1e6)) {
    return "max_rate_hz must be in (0, 1000000]";
  }
  if (!(config.max_abs_position_mm > 0.0)) return "max_abs_position_mm must be > 0";
  static const char* const levels[] = {"trace", "debug", "info", "warn",
                                       "error", "critical", "off"};
  bool level_ok = false;
  for (const char* level : levels) level_ok = level_ok || config.log_level == level;
  if (!level_ok) return "log_level must be one of trace, debug, info, warn, error, critical, off";
  return std::nullopt;
}

std::optional<std::string> apply_json(const nlohmann::json& json, Config& config) {
  if (!json.is_object()) return "config: expected a JSON object";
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
    } else if (key == "log_level") {
      error = read_string(value, key, config.log_level);
    } else {
      error = "unknown key " + key;
    }
    if (error) return error;
  }
  return std::nullopt;
}

std::optional<std::string> load_config_file(const std::string& path, Config& config) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return "cannot read config file " + path;
  std::ostringstream text;
  text << in.rdbuf();
  const Json json = Json::parse(text.str(), nullptr, /*allow_exceptions=*/false,
                                /*ignore_comments=*/false);
  if (json.is_discarded()) return path + ": not valid JSON";
  if (std::optional<std::string> error = apply_json(json, config)) return path + ": " + *error;
  return std::nullopt;
}

engine::StreamingOptions stream_options(const Config& config, double rate_hz) {
  engine::StreamSettings settings;
  settings.rate_hz = rate_hz;
  settings.lag_s = config.lag_s;
  settings.lag_frames = config.lag_frames;
  settings.warmup_frames = config.warmup_frames;
  settings.refit = config.refit;
  settings.model = config.model;
  settings.model_rank_given = config.model.rank.has_value() || config.model.tol != engine::ModelOptions{}.tol;
  settings.never_block = config.never_block;
  return engine::stream_settings(settings);
}

int output_hwm_messages(const Config& config) {
  if (config.output_hwm) return *config.output_hwm;
  const engine::StreamingOptions options = stream_options(config, config.max_rate_hz);
  const double frames = static_cast<double>(options.warmup_frames + options.lag_frames) +
                        config.max_rate_hz * 1.0;
  constexpr double frame_topics = 2.0;  // live and smoothed on one subscriber's pipe
  constexpr double most = 1 << 30;
  return static_cast<int>(std::min(most, std::ceil(frame_topics * frames)));
}

CommandLine parse_command_line(int argc, const char* const* argv) {
  CommandLine result;
  CLI::App app{"markerfilld: live gap filling of motion-capture marker streams", "markerfilld"};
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
  app.add_option("--output-hwm", output_hwm, "Output high-water mark per subscriber, messages (0 = none; default: sized from "
                 "max_rate_hz and the warm-up)");
  app.add_option("--input-hwm", input_hwm, "Input high-water mark, messages (0 = none)");
  app.add_option("--max-streams", max_streams, "Most streams served at once");
  app.add_option("--max-markers", max_markers, "Most markers per stream");
  app.add_option("--max-abs-position-mm", max_abs_position_mm,
                 "Input coordinates beyond this magnitude are rejected");
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error, critical, off");

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    result.exit_code = 0;
    result.message = app.help();
    return result;
  } catch (const CLI::ParseError& error) {
    result.exit_code = 2;
    result.message = std::string("markerfilld: ") + error.what();
    return result;
  }

  Config& config = result.config;
  if (config_path) {
    if (std::optional<std::string> error = load_config_file(*config_path, config)) {
      result.exit_code = 2;
      result.message = "markerfilld: " + *error;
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

  if (std::optional<std::string> error = validate(config)) {
    result.exit_code = 2;
    result.message = "markerfilld: invalid configuration: " + *error;
    return result;
  }
  if (result.check_config) {
    result.exit_code = 0;
    result.message = "markerfilld: configuration OK";
  }
  return result;
}

}  // namespace markerfill::server
