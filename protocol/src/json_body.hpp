#pragma once

// Shared framing and field access for the JSON-bodied messages (internal).

#include <cstddef>
#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "markerfill/protocol/errors.hpp"
#include "markerfill/protocol/header.hpp"

namespace markerfill::protocol::detail {

struct JsonMessage {
  MessageHeader header;
  nlohmann::json body;  // always an object
};

// Validates the header, the type, the body size cap and nesting depth, and parses the body
// without exceptions.
[[nodiscard]] DecodeResult<JsonMessage> decode_json_message(std::span<const std::byte> bytes,
                                                            MessageType expected_type,
                                                            const DecodeOptions& options);

// Validates the stream name for `type`, serialises `body` compactly and frames it.
EncodeStatus encode_json_message(MessageType type, std::string_view stream,
                                 const nlohmann::json& body, std::vector<std::byte>& out,
                                 const EncodeOptions& options);

// Well-formed UTF-8 (no overlong forms, surrogates or code points above U+10FFFF).
[[nodiscard]] bool is_valid_utf8(std::string_view text);

// Field readers: a missing optional key leaves `out` unchanged and succeeds; a missing
// required key or a value of the wrong type or range fails (false).
[[nodiscard]] bool read_uint(const nlohmann::json& object, const char* key, bool required,
                             std::uint64_t max, std::uint64_t& out);
[[nodiscard]] bool read_int64(const nlohmann::json& object, const char* key, bool required,
                              std::int64_t& out);
[[nodiscard]] bool read_number(const nlohmann::json& object, const char* key, bool required,
                               double& out);
[[nodiscard]] bool read_string(const nlohmann::json& object, const char* key, bool required,
                               std::string& out);
// Object-valued field; absent optional leaves `out` unchanged.
[[nodiscard]] bool read_object(const nlohmann::json& object, const char* key, bool required,
                               nlohmann::json& out);

}  // namespace markerfill::protocol::detail
