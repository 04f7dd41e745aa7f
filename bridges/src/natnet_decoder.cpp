#include "markerfill/bridges/natnet_decoder.hpp"

#include <cstdio>
#include <cstring>

namespace markerfill::bridges::natnet {

namespace {

// Little-endian cursor over one packet; every read is bounds-checked and a failed read
// leaves the reader in the failed state so callers check once per element.
class Reader {
 public:
  explicit Reader(std::span<const std::byte> bytes) : bytes_(bytes) {}

  [[nodiscard]] std::size_t remaining() const { return bytes_.size() - offset_; }
  [[nodiscard]] std::size_t offset() const { return offset_; }
  [[nodiscard]] std::optional<DecodeError> error() const { return error_; }
  void fail(DecodeError e) {
    if (!error_) error_ = e;
    offset_ = bytes_.size();
  }

  bool skip(std::size_t n) {
    if (error_ || n > remaining()) {
      fail(DecodeError::truncated);
      return false;
    }
    offset_ += n;
    return true;
  }

  template <class T>
  T read() {
    T value{};
    if (error_ || sizeof(T) > remaining()) {
      fail(DecodeError::truncated);
      return value;
    }
    // The wire is little-endian, as is every host this builds for.
    std::memcpy(&value, bytes_.data() + offset_, sizeof(T));
    offset_ += sizeof(T);
    return value;
  }

  Vec3 vec3() {
    Vec3 v;
    v.x = read<float>();
    v.y = read<float>();
    v.z = read<float>();
    return v;
  }

  Version version() {
    Version v;
    v.major = read<std::uint8_t>();
    v.minor = read<std::uint8_t>();
    v.build = read<std::uint8_t>();
    v.revision = read<std::uint8_t>();
    return v;
  }

  // NUL-terminated string; the NUL must lie inside the packet.
  std::string string() {
    if (error_) return {};
    const std::byte* begin = bytes_.data() + offset_;
    const void* nul = std::memchr(begin, 0, remaining());
    if (nul == nullptr) {
      fail(DecodeError::bad_string);
      return {};
    }
    const std::size_t length = static_cast<std::size_t>(static_cast<const std::byte*>(nul) - begin);
    std::string text(reinterpret_cast<const char*>(begin), length);
    offset_ += length + 1;
    return text;
  }

  // Fixed-size field holding a NUL-terminated string (bytes after the NUL are ignored).
  std::string fixed_string(std::size_t field_bytes) {
    if (error_ || field_bytes > remaining()) {
      fail(DecodeError::truncated);
      return {};
    }
    const char* begin = reinterpret_cast<const char*>(bytes_.data() + offset_);
    std::size_t length = 0;
    while (length < field_bytes && begin[length] != '\0') ++length;
    offset_ += field_bytes;
    return std::string(begin, length);
  }

  // An element count that must be >= 0 and leave room for `min_element_bytes` each.
  std::optional<std::size_t> count(std::size_t min_element_bytes) {
    const std::int32_t n = read<std::int32_t>();
    if (error_) return std::nullopt;
    if (n < 0 ||
        (min_element_bytes > 0 && static_cast<std::size_t>(n) > remaining() / min_element_bytes)) {
      fail(DecodeError::bad_count);
      return std::nullopt;
    }
    return static_cast<std::size_t>(n);
  }

  // The per-section byte count of NatNet 4.1+ frames (nothing before).
  std::optional<std::int32_t> section_bytes(const Version& version) {
    if (!version.at_least(4, 1)) return std::nullopt;
    return read<std::int32_t>();
  }

 private:
  std::span<const std::byte> bytes_;
  std::size_t offset_ = 0;
  std::optional<DecodeError> error_;
};

bool known_version(const Version& version) {
  return version.major >= 1 && version.major <= newest_known_major;
}

RigidBodyDescription read_rigid_body_description(Reader& r, const Version& version) {
  RigidBodyDescription d;
  if (version.major >= 2) d.name = r.string();
  d.id = r.read<std::int32_t>();
  d.parent_id = r.read<std::int32_t>();
  d.offset = r.vec3();
  if (version.major >= 3) {
    const std::optional<std::size_t> n = r.count(16);
    if (!n) return d;
    d.marker_offsets.resize(*n);
    for (Vec3& v : d.marker_offsets) v = r.vec3();
    d.active_labels.resize(*n);
    for (std::int32_t& label : d.active_labels) label = r.read<std::int32_t>();
    if (version.major >= 4) {
      d.marker_names.resize(*n);
      for (std::string& name : d.marker_names) name = r.string();
    }
  }
  return d;
}

RigidBodyData read_rigid_body(Reader& r, const Version& version) {
  RigidBodyData b;
  b.id = r.read<std::int32_t>();
  b.position = r.vec3();
  for (float& q : b.orientation) q = r.read<float>();
  if (version.major < 3) {
    // Before 3.0 each rigid body repeats its markers (positions; from 2.0 ids and sizes).
    const std::optional<std::size_t> n = r.count(12);
    if (!n) return b;
    r.skip(*n * 12);
    if (version.major >= 2) r.skip(*n * 8);
  }
  if (version.major >= 2) b.mean_error = r.read<float>();
  if (version.at_least(2, 6)) b.params = r.read<std::int16_t>();
  return b;
}

// Force plates and devices: id, channels, each a frame count and that many floats.
std::uint32_t skip_analog_section(Reader& r, const Version& version) {
  const std::optional<std::size_t> n = r.count(8);
  if (!n) return 0;
  r.section_bytes(version);
  for (std::size_t i = 0; i < *n; ++i) {
    r.read<std::int32_t>();
    const std::optional<std::size_t> channels = r.count(4);
    if (!channels) return 0;
    for (std::size_t c = 0; c < *channels; ++c) {
      const std::optional<std::size_t> frames = r.count(4);
      if (!frames) return 0;
      r.skip(*frames * 4);
    }
  }
  return static_cast<std::uint32_t>(*n);
}

}  // namespace

const char* to_string(DecodeError error) {
  switch (error) {
    case DecodeError::truncated:
      return "truncated";
    case DecodeError::size_mismatch:
      return "size_mismatch";
    case DecodeError::bad_count:
      return "bad_count";
    case DecodeError::bad_string:
      return "bad_string";
    case DecodeError::unsupported_version:
      return "unsupported_version";
    case DecodeError::unknown_description:
      return "unknown_description";
    case DecodeError::wrong_message:
      return "wrong_message";
  }
  return "unknown_error";
}

std::string to_string(const Version& version) {
  return std::to_string(version.major) + "." + std::to_string(version.minor) + "." +
         std::to_string(version.build) + "." + std::to_string(version.revision);
}

Result<Packet> split_packet(std::span<const std::byte> datagram) {
  if (datagram.size() < 4) return DecodeError::truncated;
  Reader r(datagram);
  Packet packet;
  packet.message_id = r.read<std::uint16_t>();
  const std::uint16_t payload_bytes = r.read<std::uint16_t>();
  if (payload_bytes > datagram.size() - 4) return DecodeError::size_mismatch;
  packet.payload = datagram.subspan(4, payload_bytes);
  return packet;
}

Result<ServerInfo> decode_server_info(std::span<const std::byte> payload) {
  Reader r(payload);
  ServerInfo info;
  info.application = r.fixed_string(256);
  info.application_version = r.version();
  info.natnet_version = r.version();
  if (r.error()) return *r.error();
  if (r.remaining() >= 15) {
    info.has_connection_info = true;
    info.high_resolution_clock_hz = r.read<std::uint64_t>();
    info.data_port = r.read<std::uint16_t>();
    info.multicast = r.read<std::uint8_t>() != 0;
    for (std::uint8_t& octet : info.multicast_group) octet = r.read<std::uint8_t>();
  }
  if (r.error()) return *r.error();
  return info;
}

Result<ModelDefinitions> decode_model_definitions(std::span<const std::byte> payload,
                                                  const Version& version) {
  if (!known_version(version)) return DecodeError::unsupported_version;
  Reader r(payload);
  ModelDefinitions defs;
  const std::optional<std::size_t> n = r.count(8);
  if (!n) return *r.error();
  for (std::size_t i = 0; i < *n && !r.error(); ++i) {
    const std::int32_t type = r.read<std::int32_t>();
    std::optional<std::size_t> end;
    if (version.major >= 4) {
      // From 4.0 every description states its size, so unknown types can be skipped.
      const std::optional<std::size_t> size = r.count(1);
      if (!size) break;
      if (*size > r.remaining()) {
        r.fail(DecodeError::truncated);
        break;
      }
      end = r.offset() + *size;
    }
    switch (type) {
      case 0: {
        MarkerSetDescription set;
        set.name = r.string();
        const std::optional<std::size_t> markers = r.count(1);
        if (!markers) break;
        set.marker_names.resize(*markers);
        for (std::string& name : set.marker_names) name = r.string();
        defs.marker_sets.push_back(std::move(set));
        break;
      }
      case 1:
        defs.rigid_bodies.push_back(read_rigid_body_description(r, version));
        break;
      case 2: {
        SkeletonDescription skeleton;
        skeleton.name = r.string();
        skeleton.id = r.read<std::int32_t>();
        const std::optional<std::size_t> bodies = r.count(24);
        if (!bodies) break;
        for (std::size_t b = 0; b < *bodies && !r.error(); ++b) {
          skeleton.rigid_bodies.push_back(read_rigid_body_description(r, version));
        }
        defs.skeletons.push_back(std::move(skeleton));
        break;
      }
      default:
        if (!end) {
          r.fail(DecodeError::unknown_description);
          break;
        }
        ++defs.other_descriptions;
        break;
    }
    if (end && !r.error()) {
      if (r.offset() > *end) {
        r.fail(DecodeError::size_mismatch);
      } else {
        r.skip(*end - r.offset());
      }
    }
  }
  if (r.error()) return *r.error();
  return defs;
}

Expected<void, DecodeError> decode_frame_into(std::span<const std::byte> payload,
                                              const Version& version, FrameOfData& out) {
  if (!known_version(version)) return DecodeError::unsupported_version;
  Reader r(payload);
  out.frame_number = r.read<std::int32_t>();

  std::optional<std::size_t> n = r.count(5);
  if (!n) return *r.error();
  r.section_bytes(version);
  out.marker_sets.resize(*n);
  for (MarkerSetData& set : out.marker_sets) {
    set.name = r.string();
    const std::optional<std::size_t> markers = r.count(12);
    if (!markers) return *r.error();
    set.positions.resize(*markers);
    for (Vec3& v : set.positions) v = r.vec3();
  }

  n = r.count(12);
  if (!n) return *r.error();
  r.section_bytes(version);
  out.other_markers.resize(*n);
  for (Vec3& v : out.other_markers) v = r.vec3();

  n = r.count(32);
  if (!n) return *r.error();
  r.section_bytes(version);
  out.rigid_bodies.resize(*n);
  for (RigidBodyData& body : out.rigid_bodies) body = read_rigid_body(r, version);

  out.skeletons.clear();
  if (version.at_least(2, 1)) {
    n = r.count(8);
    if (!n) return *r.error();
    r.section_bytes(version);
    out.skeletons.resize(*n);
    for (SkeletonData& skeleton : out.skeletons) {
      skeleton.id = r.read<std::int32_t>();
      const std::optional<std::size_t> bodies = r.count(32);
      if (!bodies) return *r.error();
      skeleton.rigid_bodies.resize(*bodies);
      for (RigidBodyData& body : skeleton.rigid_bodies) body = read_rigid_body(r, version);
    }
  }

  if (version.at_least(4, 1)) {
    // Assets (trained markersets) of 4.1+: skipped whole by their byte count.
    const std::optional<std::size_t> assets = r.count(0);
    if (!assets) return *r.error();
    const std::int32_t bytes = r.read<std::int32_t>();
    if (bytes < 0) return DecodeError::bad_count;
    r.skip(static_cast<std::size_t>(bytes));
  }

  out.labeled_markers.clear();
  if (version.at_least(2, 3)) {
    n = r.count(20);
    if (!n) return *r.error();
    r.section_bytes(version);
    out.labeled_markers.resize(*n);
    for (LabeledMarker& m : out.labeled_markers) {
      m.id = r.read<std::uint32_t>();
      m.position = r.vec3();
      m.size = r.read<float>();
      if (version.at_least(2, 6)) m.params = r.read<std::int16_t>();
      if (version.major >= 3) m.residual = r.read<float>();
    }
  }

  out.force_plates = version.at_least(2, 9) ? skip_analog_section(r, version) : 0;
  out.devices = version.at_least(2, 11) ? skip_analog_section(r, version) : 0;

  out.latency_s = version.major < 3 ? r.read<float>() : 0.0F;
  out.timecode = r.read<std::uint32_t>();
  out.timecode_subframe = r.read<std::uint32_t>();
  if (version.at_least(2, 7)) {
    out.timestamp_s = r.read<double>();
  } else {
    out.timestamp_s = static_cast<double>(r.read<float>());
  }
  out.mid_exposure_ticks = out.data_received_ticks = out.transmit_ticks = 0;
  if (version.major >= 3) {
    out.mid_exposure_ticks = r.read<std::uint64_t>();
    out.data_received_ticks = r.read<std::uint64_t>();
    out.transmit_ticks = r.read<std::uint64_t>();
  }
  out.precision_timestamp_s = out.precision_timestamp_fraction = 0;
  if (version.major >= 4) {
    out.precision_timestamp_s = r.read<std::uint32_t>();
    out.precision_timestamp_fraction = r.read<std::uint32_t>();
  }
  out.params = r.read<std::int16_t>();
  if (r.error()) return *r.error();
  return {};
}

std::optional<float> Response::as_float() const {
  if (bytes.size() != 4) return std::nullopt;
  float value = 0.0F;
  std::memcpy(&value, bytes.data(), 4);
  return value;
}

std::optional<std::int32_t> Response::as_int() const {
  if (bytes.size() != 4) return std::nullopt;
  std::int32_t value = 0;
  std::memcpy(&value, bytes.data(), 4);
  return value;
}

std::string timecode_string(std::uint32_t timecode, std::uint32_t subframe) {
  const unsigned hours = (timecode >> 24) & 0xff;
  const unsigned minutes = (timecode >> 16) & 0xff;
  const unsigned seconds = (timecode >> 8) & 0xff;
  const unsigned frames = timecode & 0xff;
  char text[32];
  std::snprintf(text, sizeof text, "%02u:%02u:%02u:%02u.%u", hours, minutes, seconds, frames,
                subframe);
  return text;
}

namespace {

std::vector<std::byte> with_header(MessageId id, std::vector<std::byte> payload) {
  std::vector<std::byte> out(4 + payload.size());
  const auto message = static_cast<std::uint16_t>(id);
  const auto size = static_cast<std::uint16_t>(payload.size());
  std::memcpy(out.data(), &message, 2);
  std::memcpy(out.data() + 2, &size, 2);
  if (!payload.empty()) std::memcpy(out.data() + 4, payload.data(), payload.size());
  return out;
}

}  // namespace

std::vector<std::byte> encode_connect(const Version& client_version) {
  // sSender: 256-byte application name, its version, the NatNet version it speaks.
  std::vector<std::byte> payload(264, std::byte{0});
  const char name[] = "markerfill";
  std::memcpy(payload.data(), name, sizeof name - 1);
  const std::uint8_t v[4] = {client_version.major, client_version.minor, client_version.build,
                             client_version.revision};
  std::memcpy(payload.data() + 256, v, 4);
  std::memcpy(payload.data() + 260, v, 4);
  return with_header(MessageId::connect, std::move(payload));
}

std::vector<std::byte> encode_request(MessageId id, const std::string& text) {
  std::vector<std::byte> payload;
  if (!text.empty() || id == MessageId::request) {
    payload.reserve(text.size() + 1);
    for (char c : text) payload.push_back(static_cast<std::byte>(c));
    payload.push_back(std::byte{0});
  }
  return with_header(id, std::move(payload));
}

}  // namespace markerfill::bridges::natnet
