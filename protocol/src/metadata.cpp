#include "markerfill/protocol/metadata.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "json_body.hpp"

namespace markerfill::protocol {

namespace {

constexpr std::uint64_t u32_max = std::numeric_limits<std::uint32_t>::max();
constexpr std::uint64_t u64_max = std::numeric_limits<std::uint64_t>::max();

bool is_valid_marker_name(std::string_view name) {
  if (name.empty() || name.size() > max_marker_name_bytes) return false;
  const bool has_control = std::any_of(name.begin(), name.end(), [](char c) {
    const auto u = static_cast<unsigned char>(c);
    return u < 0x20 || u == 0x7F;
  });
  return !has_control && detail::is_valid_utf8(name);
}

bool are_valid_marker_names(const std::vector<std::string>& names) {
  if (!std::all_of(names.begin(), names.end(),
                   [](const std::string& n) { return is_valid_marker_name(n); })) {
    return false;
  }
  std::vector<std::string_view> sorted(names.begin(), names.end());
  std::sort(sorted.begin(), sorted.end());
  return std::adjacent_find(sorted.begin(), sorted.end()) == sorted.end();
}

bool is_valid_rate(double rate_hz) {
  return std::isfinite(rate_hz) && rate_hz > 0.0;
}

}  // namespace

const char* to_string(ModelState state) {
  switch (state) {
    case ModelState::none:
      return "none";
    case ModelState::collecting:
      return "collecting";
    case ModelState::training:
      return "training";
    case ModelState::ready:
      return "ready";
    case ModelState::failed:
      return "failed";
  }
  return "invalid";
}

std::optional<ModelState> parse_model_state(std::string_view text) {
  for (ModelState s : {ModelState::none, ModelState::collecting, ModelState::training,
                       ModelState::ready, ModelState::failed}) {
    if (text == to_string(s)) return s;
  }
  return std::nullopt;
}

EncodeStatus encode(const MetadataMessage& message, std::vector<std::byte>& out,
                    const EncodeOptions& options) {
  if (!are_valid_marker_names(message.marker_names) || !is_valid_rate(message.rate_hz) ||
      !detail::is_valid_utf8(message.source) ||
      !parse_model_state(to_string(message.model_state))) {
    return EncodeError::bad_field;
  }
  nlohmann::json body = {
      {"session_id", message.session_id},
      {"metadata_version", message.metadata_version},
      {"marker_names", message.marker_names},
      {"units", wire_length_unit},
      {"rate_hz", message.rate_hz},
      {"source", message.source},
      {"model", {{"state", to_string(message.model_state)}, {"version", message.model_version}}},
  };
  return detail::encode_json_message(MessageType::metadata, message.stream, body, out, options);
}

DecodeResult<MetadataMessage> decode_metadata(std::span<const std::byte> bytes,
                                              const DecodeOptions& options) {
  DecodeResult<detail::JsonMessage> decoded =
      detail::decode_json_message(bytes, MessageType::metadata, options);
  if (!decoded) return decoded.error();
  const nlohmann::json& body = decoded->body;

  MetadataMessage message;
  message.stream.assign(decoded->header.stream);
  std::uint64_t metadata_version = 0;
  std::string units;
  if (!detail::read_uint(body, "session_id", false, u64_max, message.session_id) ||
      !detail::read_uint(body, "metadata_version", true, u32_max, metadata_version) ||
      !detail::read_string(body, "units", true, units) || units != wire_length_unit ||
      !detail::read_number(body, "rate_hz", true, message.rate_hz) ||
      !is_valid_rate(message.rate_hz) ||
      !detail::read_string(body, "source", false, message.source)) {
    return DecodeError::bad_field;
  }
  message.metadata_version = static_cast<std::uint32_t>(metadata_version);

  const auto names = body.find("marker_names");
  if (names == body.end() || !names->is_array()) return DecodeError::bad_field;
  message.marker_names.reserve(names->size());
  for (const nlohmann::json& name : *names) {
    if (!name.is_string()) return DecodeError::bad_field;
    message.marker_names.push_back(name.get_ref<const std::string&>());
  }
  if (!are_valid_marker_names(message.marker_names)) return DecodeError::bad_field;

  nlohmann::json model = nlohmann::json::object();
  if (!detail::read_object(body, "model", false, model)) return DecodeError::bad_field;
  std::string model_state = to_string(ModelState::none);
  std::uint64_t model_version = 0;
  if (!detail::read_string(model, "state", false, model_state) ||
      !detail::read_uint(model, "version", false, u32_max, model_version)) {
    return DecodeError::bad_field;
  }
  const std::optional<ModelState> state = parse_model_state(model_state);
  if (!state) return DecodeError::bad_field;
  message.model_state = *state;
  message.model_version = static_cast<std::uint32_t>(model_version);
  return message;
}

}  // namespace markerfill::protocol
