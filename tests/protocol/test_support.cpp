#include "test_support.hpp"

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <limits>

namespace markerfill::protocol::test {

namespace {

constexpr char stream_chars[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_.-";

std::size_t uniform_size(Rng& rng, std::size_t lo, std::size_t hi) {
  return std::uniform_int_distribution<std::size_t>(lo, hi)(rng);
}

// Random well-formed UTF-8 mixing ASCII, 2-, 3- and 4-byte sequences; no control characters.
std::string random_text(Rng& rng, std::size_t max_code_points) {
  static const char* const pieces[] = {"a",
                                       "Z",
                                       "7",
                                       " ",
                                       ":",
                                       "_",
                                       "\"",
                                       "\\",
                                       "/",
                                       "\xC3\xA9",           // é
                                       "\xCE\xA9",           // Ω
                                       "\xE2\x82\xAC",       // €
                                       "\xE6\xBC\xA2",       // 漢
                                       "\xF0\x9F\x98\x80"};  // 😀
  std::string text;
  const std::size_t n = uniform_size(rng, 0, max_code_points);
  for (std::size_t i = 0; i < n; ++i) text += pieces[uniform_size(rng, 0, std::size(pieces) - 1)];
  return text;
}

nlohmann::json random_json_value(Rng& rng, int depth) {
  const std::size_t kind = uniform_size(rng, 0, depth > 0 ? 6 : 4);
  switch (kind) {
    case 0:
      return std::uniform_int_distribution<std::int64_t>(-1'000'000'000'000,
                                                         1'000'000'000'000)(rng);
    case 1:
      return std::uniform_real_distribution<double>(-1e6, 1e6)(rng);
    case 2:
      return random_text(rng, 8);
    case 3:
      return uniform_size(rng, 0, 1) == 1;
    case 4:
      return nullptr;
    case 5: {
      nlohmann::json array = nlohmann::json::array();
      for (std::size_t i = uniform_size(rng, 0, 4); i > 0; --i) {
        array.push_back(random_json_value(rng, depth - 1));
      }
      return array;
    }
    default: {
      nlohmann::json object = nlohmann::json::object();
      for (std::size_t i = uniform_size(rng, 0, 4); i > 0; --i) {
        object[random_text(rng, 6)] = random_json_value(rng, depth - 1);
      }
      return object;
    }
  }
}

nlohmann::json random_json_object(Rng& rng) {
  nlohmann::json object = nlohmann::json::object();
  for (std::size_t i = uniform_size(rng, 0, 5); i > 0; --i) {
    object[random_text(rng, 6)] = random_json_value(rng, 3);
  }
  return object;
}

}  // namespace

FrameMessage example_frame() {
  constexpr double nan = std::numeric_limits<double>::quiet_NaN();
  constexpr float nan_f = std::numeric_limits<float>::quiet_NaN();
  FrameMessage frame;
  frame.stream = "walk";
  frame.session_id = 0x0123456789ABCDEF;
  frame.sequence = 42;
  frame.source_frame = 1234;
  frame.capture_time_ns = 1'000'000'000;
  frame.receive_time_ns = 1'000'250'000;
  frame.publish_time_ns = 1'000'500'000;
  frame.metadata_version = 1;
  frame.positions_mm = {100.0, -250.5, 1200.0, 102.25, -240.0, 1190.5, nan, nan, nan};
  frame.states = {MarkerState::observed, MarkerState::filled_live, MarkerState::unfillable};
  frame.predictors = {0, predictor_subspace | predictor_relational, 0};
  frame.sd_mm = {nan_f, 1.5f, nan_f};
  return frame;
}

std::string random_stream_name(Rng& rng) {
  std::string name(uniform_size(rng, 1, max_stream_name_bytes), ' ');
  for (char& c : name) c = stream_chars[uniform_size(rng, 0, sizeof stream_chars - 2)];
  return name;
}

double random_position_mm(Rng& rng) {
  switch (uniform_size(rng, 0, 15)) {
    case 0:
      return std::numeric_limits<double>::quiet_NaN();
    case 1:
      return std::bit_cast<double>(std::uint64_t{0x7FF8'0000'DEAD'BEEF});  // NaN with payload
    case 2:
      return std::bit_cast<double>(std::uint64_t{0xFFF0'0000'0000'0001});  // negative sNaN
    case 3:
      return uniform_size(rng, 0, 1) ? std::numeric_limits<double>::infinity()
                                     : -std::numeric_limits<double>::infinity();
    case 4:
      return uniform_size(rng, 0, 1) ? 0.0 : -0.0;
    case 5:
      return std::numeric_limits<double>::denorm_min() *
             static_cast<double>(uniform_size(rng, 1, 9));
    default:
      return std::uniform_real_distribution<double>(-5000.0, 5000.0)(rng);
  }
}

FrameMessage random_frame(Rng& rng, std::size_t marker_count, bool with_sd) {
  FrameMessage frame;
  frame.stream = random_stream_name(rng);
  frame.smoothed = uniform_size(rng, 0, 1) == 1;
  frame.session_id = rng();
  frame.sequence = rng();
  frame.source_frame = static_cast<std::int64_t>(rng());
  frame.capture_time_ns = static_cast<std::int64_t>(rng());
  frame.receive_time_ns = static_cast<std::int64_t>(rng());
  frame.publish_time_ns = static_cast<std::int64_t>(rng());
  frame.metadata_version = static_cast<std::uint32_t>(rng());
  frame.positions_mm.resize(3 * marker_count);
  for (double& v : frame.positions_mm) v = random_position_mm(rng);
  frame.states.resize(marker_count);
  for (MarkerState& s : frame.states) {
    s = static_cast<MarkerState>(uniform_size(rng, 0, max_marker_state));
  }
  // Half the frames spell all-zero predictors as an empty vector; decoding fills them in.
  frame.predictors.resize(uniform_size(rng, 0, 1) == 1 ? marker_count : 0);
  for (std::uint8_t& p : frame.predictors) {
    p = static_cast<std::uint8_t>(uniform_size(rng, 0, predictor_bits_defined));
  }
  if (with_sd && marker_count > 0) {
    frame.sd_mm.resize(marker_count);
    for (float& v : frame.sd_mm) {
      v = uniform_size(rng, 0, 4) == 0 ? std::numeric_limits<float>::quiet_NaN()
                                       : std::uniform_real_distribution<float>(0.0f, 50.0f)(rng);
    }
  }
  return frame;
}

MetadataMessage random_metadata(Rng& rng, std::size_t marker_count) {
  MetadataMessage message;
  message.stream = random_stream_name(rng);
  message.session_id = rng();
  message.metadata_version = static_cast<std::uint32_t>(rng());
  for (std::size_t i = 0; i < marker_count; ++i) {
    // Index suffix keeps names unique; the prefix exercises escaping and multibyte UTF-8.
    message.marker_names.push_back(random_text(rng, 6) + "#" + std::to_string(i));
  }
  const double rates[] = {50.0, 100.0, 119.88, 120.0, 240.0, 1000.0};
  message.rate_hz = rates[uniform_size(rng, 0, std::size(rates) - 1)];
  message.source = random_text(rng, 40);
  message.model_state = static_cast<ModelState>(uniform_size(rng, 0, 4));
  message.model_version = static_cast<std::uint32_t>(rng());
  return message;
}

EndOfStreamMessage random_end_of_stream(Rng& rng) {
  EndOfStreamMessage message;
  message.stream = random_stream_name(rng);
  message.session_id = rng();
  message.frame_count = rng();
  message.last_source_frame = static_cast<std::int64_t>(rng());
  return message;
}

StatusMessage random_status(Rng& rng, bool daemon_wide) {
  StatusMessage message;
  message.stream = daemon_wide ? std::string{} : random_stream_name(rng);
  message.session_id = rng();
  message.time_ns = static_cast<std::int64_t>(rng());
  message.message = random_text(rng, 30);
  message.details = random_json_object(rng);
  return message;
}

ControlMessage random_control(Rng& rng, bool daemon_wide) {
  ControlMessage message;
  message.stream = daemon_wide ? std::string{} : random_stream_name(rng);
  message.request = uniform_size(rng, 0, 1) ? ControlRequest::status : ControlRequest::metadata;
  message.args = random_json_object(rng);
  return message;
}

std::vector<std::byte> encode_or_die(const Message& message) {
  std::vector<std::byte> bytes;
  const EncodeStatus status = encode(message, bytes);
  if (!status) {
    std::cerr << "encode_or_die: " << to_string(status.error()) << "\n";
    std::abort();
  }
  return bytes;
}

std::vector<std::vector<std::byte>> sample_encodings(Rng& rng) {
  std::vector<std::vector<std::byte>> out;
  out.push_back(encode_or_die(example_frame()));
  for (std::size_t markers : {0, 1, 2, 3, 7, 40}) {
    out.push_back(encode_or_die(random_frame(rng, markers, false)));
    out.push_back(encode_or_die(random_frame(rng, markers, true)));
  }
  out.push_back(encode_or_die(random_metadata(rng, 0)));
  out.push_back(encode_or_die(random_metadata(rng, 5)));
  out.push_back(encode_or_die(random_end_of_stream(rng)));
  out.push_back(encode_or_die(random_status(rng, true)));
  out.push_back(encode_or_die(random_status(rng, false)));
  out.push_back(encode_or_die(random_control(rng, true)));
  out.push_back(encode_or_die(random_control(rng, false)));
  return out;
}

bool parse_hex(std::string_view text, std::vector<std::byte>& out) {
  out.clear();
  int pending = -1;
  bool in_comment = false;
  for (char c : text) {
    if (in_comment) {
      in_comment = c != '\n';
      continue;
    }
    if (c == '#') {
      in_comment = true;
      continue;
    }
    if (c == ' ' || c == '\n' || c == '\r' || c == '\t') continue;
    int digit = -1;
    if (c >= '0' && c <= '9') digit = c - '0';
    if (c >= 'a' && c <= 'f') digit = c - 'a' + 10;
    if (c >= 'A' && c <= 'F') digit = c - 'A' + 10;
    if (digit < 0) return false;
    if (pending < 0) {
      pending = digit;
    } else {
      out.push_back(static_cast<std::byte>(pending * 16 + digit));
      pending = -1;
    }
  }
  return pending < 0;
}

std::string to_hex(std::span<const std::byte> bytes) {
  static const char digits[] = "0123456789abcdef";
  std::string text;
  for (std::size_t i = 0; i < bytes.size(); ++i) {
    const auto b = std::to_integer<unsigned>(bytes[i]);
    if (i != 0) text += (i % 16 == 0) ? '\n' : ' ';
    text += digits[b >> 4];
    text += digits[b & 0xF];
  }
  return text;
}

std::vector<std::byte> raw_message(std::uint8_t type, std::uint8_t flags, std::string_view stream,
                                   std::span<const std::byte> body) {
  std::vector<std::byte> bytes;
  const auto put = [&](std::uint64_t value, int width) {
    for (int i = 0; i < width; ++i)
      bytes.push_back(static_cast<std::byte>((value >> (8 * i)) & 0xFF));
  };
  for (char c : std::string_view("MKFL")) bytes.push_back(static_cast<std::byte>(c));
  put(protocol_version, 2);
  put(type, 1);
  put(flags, 1);
  put(0, 4);  // total length, patched below
  put(stream.size(), 1);
  for (char c : stream) bytes.push_back(static_cast<std::byte>(c));
  while (bytes.size() % 8 != 0) bytes.push_back(std::byte{0});
  bytes.insert(bytes.end(), body.begin(), body.end());
  patch_u32(bytes, 8, static_cast<std::uint32_t>(bytes.size()));
  return bytes;
}

std::vector<std::byte> raw_json_message(MessageType type, std::string_view stream,
                                        std::string_view json_text) {
  const std::span<const std::byte> body(reinterpret_cast<const std::byte*>(json_text.data()),
                                        json_text.size());
  return raw_message(static_cast<std::uint8_t>(type), 0, stream, body);
}

void patch_u32(std::vector<std::byte>& bytes, std::size_t offset, std::uint32_t value) {
  for (std::size_t i = 0; i < 4; ++i)
    bytes[offset + i] = static_cast<std::byte>((value >> (8 * i)) & 0xFF);
}

}  // namespace markerfill::protocol::test
