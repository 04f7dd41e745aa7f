#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "markerfill/common/expected.hpp"

// Decoders for OptiTrack NatNet packets (command port 1510, data port 1511), written from the
// protocol's public description. Pure functions of bytes: no sockets, never throw, every count
// and length checked against the packet before use.
namespace markerfill::bridges::natnet {

inline constexpr std::uint16_t default_command_port = 1510;
inline constexpr std::uint16_t default_data_port = 1511;
inline constexpr const char* default_multicast_group = "239.255.42.99";
// The largest NatNet major version whose frame layout this decoder knows.
inline constexpr std::uint8_t newest_known_major = 4;

enum class MessageId : std::uint16_t {
  connect = 0,
  server_info = 1,
  request = 2,
  response = 3,
  request_model_definitions = 4,
  model_definitions = 5,
  request_frame = 6,
  frame_of_data = 7,
  message_string = 8,
  disconnect = 9,
  keep_alive = 10,
  disconnect_by_timeout = 11,
  echo_request = 12,
  echo_response = 13,
  discovery = 14,
  unrecognized_request = 100,
};

enum class DecodeError {
  truncated,            // a field runs past the end of the packet
  size_mismatch,        // the header's byte count disagrees with the datagram
  bad_count,            // a negative or impossible element count
  bad_string,           // a string without its terminating NUL inside the packet
  unsupported_version,  // a NatNet major version newer than newest_known_major (or 0)
  unknown_description,  // a model-definition type that cannot be skipped (before 4.0)
  wrong_message,        // the packet is not the message the decoder was asked for
};

[[nodiscard]] const char* to_string(DecodeError error);

template <class T>
using Result = Expected<T, DecodeError>;

struct Version {
  std::uint8_t major = 0;
  std::uint8_t minor = 0;
  std::uint8_t build = 0;
  std::uint8_t revision = 0;
  friend bool operator==(const Version&, const Version&) = default;
  // a >= b in (major, minor) order.
  [[nodiscard]] bool at_least(int major_wanted, int minor_wanted) const {
    return major > major_wanted || (major == major_wanted && minor >= minor_wanted);
  }
};

[[nodiscard]] std::string to_string(const Version& version);  // "3.0.0.0"

// A whole datagram: message id and the payload the header's byte count covers.
struct Packet {
  std::uint16_t message_id = 0;
  std::span<const std::byte> payload;
};

// Splits a datagram into header and payload; the byte count must match the datagram (frames
// may carry padding after the count, which is ignored).
[[nodiscard]] Result<Packet> split_packet(std::span<const std::byte> datagram);

// NAT_SERVERINFO (sender name and versions; from NatNet 3.0 the clock and data-port fields).
struct ServerInfo {
  std::string application;  // "Motive"
  Version application_version;
  Version natnet_version;
  bool has_connection_info = false;  // the fields below were present
  std::uint64_t high_resolution_clock_hz = 0;
  std::uint16_t data_port = 0;
  bool multicast = false;
  std::array<std::uint8_t, 4> multicast_group{};
};

[[nodiscard]] Result<ServerInfo> decode_server_info(std::span<const std::byte> payload);

struct Vec3 {
  float x = 0.0F;
  float y = 0.0F;
  float z = 0.0F;
};

struct MarkerSetDescription {
  std::string name;
  std::vector<std::string> marker_names;
};

struct RigidBodyDescription {
  std::string name;  // empty before NatNet 2.0
  std::int32_t id = 0;
  std::int32_t parent_id = -1;
  Vec3 offset;
  std::vector<Vec3> marker_offsets;         // NatNet 3.0+
  std::vector<std::int32_t> active_labels;  // NatNet 3.0+
  std::vector<std::string> marker_names;    // NatNet 4.0+
};

struct SkeletonDescription {
  std::string name;
  std::int32_t id = 0;
  std::vector<RigidBodyDescription> rigid_bodies;
};

// NAT_MODELDEF. Force plates, devices, cameras and assets are skipped and counted.
struct ModelDefinitions {
  std::vector<MarkerSetDescription> marker_sets;
  std::vector<RigidBodyDescription> rigid_bodies;
  std::vector<SkeletonDescription> skeletons;
  std::uint32_t other_descriptions = 0;
};

[[nodiscard]] Result<ModelDefinitions> decode_model_definitions(std::span<const std::byte> payload,
                                                                const Version& version);

struct MarkerSetData {
  std::string name;
  std::vector<Vec3> positions;
};

struct RigidBodyData {
  std::int32_t id = 0;
  Vec3 position;
  std::array<float, 4> orientation{};  // qx, qy, qz, qw
  float mean_error = 0.0F;             // metres
  std::int16_t params = 0;             // bit 0: tracking valid (NatNet 2.6+)
  [[nodiscard]] bool tracking_valid() const { return (params & 0x01) != 0; }
};

struct SkeletonData {
  std::int32_t id = 0;
  std::vector<RigidBodyData> rigid_bodies;
};

struct LabeledMarker {
  std::uint32_t id = 0;  // model id << 16 | marker id (NatNet 3.0+)
  Vec3 position;         // metres
  float size = 0.0F;     // metres
  std::int16_t params = 0;
  float residual = 0.0F;  // metres (NatNet 3.0+)

  [[nodiscard]] std::uint16_t model_id() const { return static_cast<std::uint16_t>(id >> 16); }
  [[nodiscard]] std::uint16_t marker_id() const { return static_cast<std::uint16_t>(id & 0xffff); }
  [[nodiscard]] bool occluded() const { return (params & 0x01) != 0; }
  [[nodiscard]] bool point_cloud_solved() const { return (params & 0x02) != 0; }
  [[nodiscard]] bool model_solved() const { return (params & 0x04) != 0; }
  [[nodiscard]] bool has_model() const { return (params & 0x08) != 0; }
  [[nodiscard]] bool unlabeled() const { return (params & 0x10) != 0; }
  [[nodiscard]] bool active() const { return (params & 0x20) != 0; }
};

// NAT_FRAMEOFDATA. Analog channels of force plates and devices are skipped and counted.
struct FrameOfData {
  std::int32_t frame_number = 0;
  std::vector<MarkerSetData> marker_sets;
  std::vector<Vec3> other_markers;
  std::vector<RigidBodyData> rigid_bodies;
  std::vector<SkeletonData> skeletons;
  std::vector<LabeledMarker> labeled_markers;
  std::uint32_t force_plates = 0;
  std::uint32_t devices = 0;
  float latency_s = 0.0F;  // before NatNet 3.0 only
  std::uint32_t timecode = 0;
  std::uint32_t timecode_subframe = 0;
  double timestamp_s = 0.0;  // seconds since the server started
  // Server high-resolution clock ticks (NatNet 3.0+; ServerInfo::high_resolution_clock_hz).
  std::uint64_t mid_exposure_ticks = 0;
  std::uint64_t data_received_ticks = 0;
  std::uint64_t transmit_ticks = 0;
  std::uint32_t precision_timestamp_s = 0;         // NatNet 4.0+
  std::uint32_t precision_timestamp_fraction = 0;  // NatNet 4.0+
  std::int16_t params = 0;

  [[nodiscard]] bool is_recording() const { return (params & 0x01) != 0; }
  [[nodiscard]] bool tracked_models_changed() const { return (params & 0x02) != 0; }
};

// Decodes into `out`, reusing its vectors' capacity.
[[nodiscard]] Expected<void, DecodeError> decode_frame_into(std::span<const std::byte> payload,
                                                            const Version& version,
                                                            FrameOfData& out);

// NAT_RESPONSE to a NAT_REQUEST: a 4-byte value (int or float, per request) or a string.
struct Response {
  std::span<const std::byte> bytes;
  [[nodiscard]] std::optional<float> as_float() const;
  [[nodiscard]] std::optional<std::int32_t> as_int() const;
};

// "SMPTE hh:mm:ss:ff.s" as SampleClient prints a timecode.
[[nodiscard]] std::string timecode_string(std::uint32_t timecode, std::uint32_t subframe);

// Client packets: header + payload, ready to send.
[[nodiscard]] std::vector<std::byte> encode_connect(const Version& client_version);
[[nodiscard]] std::vector<std::byte> encode_request(MessageId id, const std::string& text = {});

}  // namespace markerfill::bridges::natnet
