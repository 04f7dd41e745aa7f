#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "markerfill/common/expected.hpp"

// The Qualisys Track Manager real-time protocol (TCP, little-endian port), written from the
// protocol's public description and the layouts Qualisys' RT SDKs read. Pure functions of
// bytes: no sockets, never throw, every length checked before use.
namespace markerfill::bridges::qtm {

// QTM's base port is 22222; clients that want little-endian packets connect to base + 1.
inline constexpr std::uint16_t default_base_port = 22222;
inline constexpr std::uint16_t default_little_endian_port = 22223;
inline constexpr std::size_t header_bytes = 8;  // size (including the header), type
// The protocol versions this codec speaks: 3D positions as float32 since 1.8.
inline constexpr int major_version = 1;
inline constexpr int oldest_minor_version = 8;
inline constexpr int newest_minor_version = 28;

enum class PacketType : std::uint32_t {
  error = 0,
  command = 1,
  xml = 2,
  data = 3,
  no_more_data = 4,
  c3d_file = 5,
  event = 6,
  discover = 7,
  qtm_file = 8,
  none = 9,
};

enum class Event : std::uint8_t {
  connected = 1,
  connection_closed = 2,
  capture_started = 3,
  capture_stopped = 4,
  calibration_started = 6,
  calibration_stopped = 7,
  rt_from_file_started = 8,
  rt_from_file_stopped = 9,
  waiting_for_trigger = 10,
  camera_settings_changed = 11,
  qtm_shutting_down = 12,
  capture_saved = 13,
};

// Data component types (the values on the wire).
enum class ComponentType : std::uint32_t {
  three_d = 1,
  three_d_no_labels = 2,
  three_d_residual = 9,
  three_d_no_labels_residual = 10,
};

// The 3D components a client asked for, as bits.
enum ComponentBits : std::uint8_t {
  component_3d = 1,
  component_3d_residual = 2,
  component_3d_no_labels = 4,
};

enum class DecodeError {
  bad_size,       // the header's size is below the header or above the allowed maximum
  bad_type,       // a packet type the protocol does not define
  bad_string,     // a command or XML packet that is not NUL-terminated printable text
  truncated,      // a field runs past the end of the packet
  bad_count,      // a component or marker count the packet cannot hold
  wrong_message,  // not the packet type the decoder was asked for
};

[[nodiscard]] const char* to_string(DecodeError error);

template <class T>
using Result = Expected<T, DecodeError>;

struct Packet {
  PacketType type = PacketType::none;
  std::span<const std::byte> payload;  // the bytes after the header
  std::size_t size_bytes = 0;          // header included
};

// The first whole packet at the start of `buffer` (bytes received so far on a stream), or
// nullopt when more bytes are needed. A size outside [header_bytes, max_packet_bytes] or an
// unknown type is an error: the stream cannot be resynchronised and should be closed.
[[nodiscard]] Result<std::optional<Packet>> next_packet(std::span<const std::byte> buffer,
                                                        std::uint32_t max_packet_bytes);

// The text of a command, error or XML packet, without its terminating NUL(s).
[[nodiscard]] Result<std::string> packet_text(const Packet& packet);

// How a client asked frames to be streamed.
struct StreamRate {
  enum class Kind { all_frames, frequency, frequency_divisor };
  Kind kind = Kind::all_frames;
  std::uint32_t value = 0;  // Hz for frequency, n for frequency_divisor
};

enum class CommandKind {
  version,             // "Version" (query) or "Version 1.25" (set)
  qtm_version,         // "QTMVersion"
  byte_order,          // "ByteOrder"
  get_state,           // "GetState"
  get_parameters,      // "GetParameters General 3D ..."
  get_current_frame,   // "GetCurrentFrame 3D ..."
  stream_frames,       // "StreamFrames AllFrames | Frequency:n | FrequencyDivisor:n 3D ..."
  stream_frames_stop,  // "StreamFrames Stop"
  quit,                // "Quit" or "Disconnect"
};

struct Command {
  CommandKind kind = CommandKind::quit;
  std::optional<int> set_minor_version;  // Version 1.<n>
  bool parameters_general = false;
  bool parameters_3d = false;
  bool parameters_all = false;
  std::uint8_t components = 0;  // ComponentBits
  StreamRate rate;
};

// Parses a command as a client sends it (keywords are case-insensitive). On error, the text
// for the error packet that answers it.
[[nodiscard]] Expected<Command, std::string> parse_command(std::string_view text);

// What GetParameters describes.
struct Parameters {
  double frequency_hz = 0.0;
  std::vector<std::string> labels;
  std::string axis_upwards = "+Z";
};

// The XML of GetParameters (General and/or The_3D) for protocol version 1.<minor_version>.
[[nodiscard]] std::string parameters_xml(const Parameters& parameters, bool general, bool three_d,
                                         int minor_version);

// Reads what a bridge needs from GetParameters XML: General/Frequency (0 when the section is
// absent), The_3D AxisUpwards and the Label names in order (entities decoded). Not a general
// XML parser: elements are found by name, attributes and comments are not interpreted.
// nullopt when there is no The_3D section or its Labels count disagrees with the labels.
[[nodiscard]] std::optional<Parameters> parse_parameters_xml(std::string_view xml);

// Replaces `out` with a command, error or XML packet carrying `text` and its NUL.
void encode_text_packet(PacketType type, std::string_view text, std::vector<std::byte>& out);
void encode_event(Event event, std::vector<std::byte>& out);
void encode_no_more_data(std::vector<std::byte>& out);

// One frame of 3D data: xyz per marker in label order (mm, NaN = missing), residual per marker.
struct DataFrame {
  std::uint64_t timestamp_us = 0;
  std::uint32_t frame_number = 0;
  std::span<const float> xyz_mm;
  std::span<const float> residual_mm;  // one per marker
};

// Replaces `out` with a data packet holding the requested components, in the order 3D, 3DRes,
// 3DNoLabels (ids are the label index + 1). Drop rates are 0.
void encode_data(const DataFrame& frame, std::uint8_t components, std::vector<std::byte>& out);

// A decoded data packet's 3D content (for clients of QTM).
struct DecodedFrame {
  std::uint64_t timestamp_us = 0;
  std::uint32_t frame_number = 0;
  bool has_3d = false;
  bool has_residual = false;
  std::vector<float> xyz_mm;
  std::vector<float> residual_mm;
};

// Decodes the payload of a data packet; components other than 3D and 3DRes are skipped.
[[nodiscard]] Result<DecodedFrame> decode_data(const Packet& packet);
[[nodiscard]] Result<Event> decode_event(const Packet& packet);

}  // namespace markerfill::bridges::qtm
