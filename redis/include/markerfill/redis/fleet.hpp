#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace markerfill::redis {

// Key names of a markerfill fleet (docs/fleet.md).
inline std::string input_key(std::string_view stream) {
  return "markerfill:in:" + std::string(stream);
}
inline std::string output_key(std::string_view stream, std::string_view topic) {
  return "markerfill:out:" + std::string(stream) + ":" + std::string(topic);  // live|smoothed|meta
}
inline std::string owner_key(std::string_view stream) {
  return "markerfill:owner:" + std::string(stream);
}
inline std::string checkpoint_key(std::string_view stream) {
  return "markerfill:ckpt:" + std::string(stream);
}
inline std::string status_key(std::string_view worker) {
  return "markerfill:status:" + std::string(worker);
}
inline constexpr std::string_view streams_key = "markerfill:streams";  // set of stream names
inline constexpr std::string_view message_field = "m";  // the entry field with the wire bytes

// What a new owner needs to continue a stream (layout in protocol/README.md, "Fleet checkpoint").
struct Checkpoint {
  // Input entry that opened the model in use (its Metadata): the replay starts there, so the
  // filter, smoother and model schedule re-converge to exactly the state the old owner had.
  std::string epoch_start_id;
  std::string last_input_id;           // newest input entry processed
  std::uint64_t frames_processed = 0;  // frames of the epoch up to last_input_id
  std::vector<std::byte> metadata;     // wire bytes of the Metadata in use
};

inline constexpr std::uint16_t checkpoint_version = 1;

[[nodiscard]] std::vector<std::byte> encode_checkpoint(const Checkpoint& checkpoint);
// std::nullopt for bytes that are not a checkpoint of a version we read.
[[nodiscard]] std::optional<Checkpoint> decode_checkpoint(std::span<const std::byte> bytes);

}  // namespace markerfill::redis
