#include "markerfill/redis/fleet.hpp"

#include <cstring>

namespace markerfill::redis {
namespace {

constexpr char checkpoint_magic[4] = {'M', 'F', 'C', 'K'};

void put_u16(std::vector<std::byte>& out, std::uint16_t v) {
  for (int i = 0; i < 2; ++i) out.push_back(static_cast<std::byte>((v >> (8 * i)) & 0xFF));
}
void put_u32(std::vector<std::byte>& out, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::byte>((v >> (8 * i)) & 0xFF));
}
void put_u64(std::vector<std::byte>& out, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<std::byte>((v >> (8 * i)) & 0xFF));
}
void put_text(std::vector<std::byte>& out, std::string_view text) {
  put_u16(out, static_cast<std::uint16_t>(text.size()));
  for (char c : text) out.push_back(static_cast<std::byte>(c));
}

// Bounds-checked little-endian reader.
class Reader {
 public:
  explicit Reader(std::span<const std::byte> bytes) : bytes_(bytes) {}
  bool uint(std::size_t n, std::uint64_t& v) {
    if (bytes_.size() - at_ < n) return false;
    v = 0;
    for (std::size_t i = 0; i < n; ++i) {
      v |= static_cast<std::uint64_t>(std::to_integer<std::uint8_t>(bytes_[at_ + i])) << (8 * i);
    }
    at_ += n;
    return true;
  }
  bool raw(std::size_t n, std::span<const std::byte>& out) {
    if (bytes_.size() - at_ < n) return false;
    out = bytes_.subspan(at_, n);
    at_ += n;
    return true;
  }
  bool text(std::string& out) {
    std::uint64_t n = 0;
    std::span<const std::byte> span;
    if (!uint(2, n) || !raw(n, span)) return false;
    out.assign(reinterpret_cast<const char*>(span.data()), span.size());
    return true;
  }
  [[nodiscard]] bool done() const { return at_ == bytes_.size(); }

 private:
  std::span<const std::byte> bytes_;
  std::size_t at_ = 0;
};

}  // namespace

std::vector<std::byte> encode_checkpoint(const Checkpoint& checkpoint) {
  std::vector<std::byte> out;
  out.reserve(32 + checkpoint.metadata.size());
  for (char c : checkpoint_magic) out.push_back(static_cast<std::byte>(c));
  put_u16(out, checkpoint_version);
  put_u16(out, 0);
  put_u64(out, checkpoint.frames_processed);
  put_text(out, checkpoint.epoch_start_id);
  put_text(out, checkpoint.last_input_id);
  put_u32(out, static_cast<std::uint32_t>(checkpoint.metadata.size()));
  out.insert(out.end(), checkpoint.metadata.begin(), checkpoint.metadata.end());
  return out;
}

std::optional<Checkpoint> decode_checkpoint(std::span<const std::byte> bytes) {
  Reader reader(bytes);
  std::span<const std::byte> magic;
  if (!reader.raw(4, magic) || std::memcmp(magic.data(), checkpoint_magic, 4) != 0) {
    return std::nullopt;
  }
  std::uint64_t version = 0;
  std::uint64_t reserved = 0;
  if (!reader.uint(2, version) || version != checkpoint_version || !reader.uint(2, reserved) ||
      reserved != 0) {
    return std::nullopt;
  }
  Checkpoint out;
  std::uint64_t metadata_bytes = 0;
  std::span<const std::byte> metadata;
  if (!reader.uint(8, out.frames_processed) || !reader.text(out.epoch_start_id) ||
      !reader.text(out.last_input_id) || !reader.uint(4, metadata_bytes) ||
      !reader.raw(metadata_bytes, metadata) || !reader.done()) {
    return std::nullopt;
  }
  out.metadata.assign(metadata.begin(), metadata.end());
  return out;
}

}  // namespace markerfill::redis
