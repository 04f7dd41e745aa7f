#pragma once

// A minimal C3D reader for tests only, written from the C3D User Guide (c3d.org) and sharing no
// code with markerfill's reader, so that markerfill's own reader is not the only judge of what
// its writer produces.
//
// What it relies on (word numbers from 1, 16-bit words):
//  - 512-byte blocks; header block byte 1 = first parameter block, byte 2 = 0x50;
//  - header word 2 = points, word 3 = analog measurements per frame (all channels), words 4 / 5
//    = first / last frame, words 7-8 = scale (float), word 9 = data start block;
//  - parameter section: byte 3 = number of parameter blocks, byte 4 = processor (84 Intel,
//    85 DEC, 86 MIPS); then entries: name length (signed), id (negative = group), name,
//    16-bit offset to the next entry (from the offset field), and for parameters: type (-1 char,
//    1 byte, 2 int16, 4 float), dimension count, dimensions, data;
//  - data: per frame, X Y Z and a 4th word per point, then the analog measurements; all int16
//    when the scale is positive, all float when negative.
// DEC floats are converted by the usual byte permutation (VAX F = IEEE bits with the words
// swapped and the value four times larger).

#include <bit>
#include <cctype>
#include <cstdint>
#include <cstring>
#include <optional>
#include <string>
#include <vector>

namespace markerfill::testing {

class ManualC3d {
 public:
  explicit ManualC3d(std::vector<std::uint8_t> bytes) : bytes_(std::move(bytes)) {
    if (bytes_.size() < 512 || bytes_[1] != 0x50 || bytes_[0] == 0) return;
    parameter_start_ = (static_cast<std::size_t>(bytes_[0]) - 1) * 512;
    if (parameter_start_ + 4 > bytes_.size()) return;
    processor_ = bytes_[parameter_start_ + 3];
    if (processor_ < 84 || processor_ > 86) return;
    walk_parameters();
    points_ = u16(2);
    analog_words_ = u16(4);
    const double header_scale = real(12);
    scale_ = parameter_real("POINT", "SCALE").value_or(header_scale);
    is_float_ = scale_ < 0.0;
    data_start_ = (parameter_u16("POINT", "DATA_START").value_or(u16(16)) - 1) * 512;
    const std::size_t first = u16(6);
    const std::size_t last = u16(8);
    frames_ = last >= first ? last - first + 1 : 0;
    frame_bytes_ = (4 * points_ + analog_words_) * word_bytes();
    if (frame_bytes_ > 0 && data_start_ + frames_ * frame_bytes_ > bytes_.size()) {
      frames_ = (bytes_.size() - data_start_) / frame_bytes_;
    }
    ok_ = data_start_ > parameter_start_ && data_start_ <= bytes_.size();
  }

  [[nodiscard]] bool ok() const { return ok_; }
  [[nodiscard]] const std::vector<std::uint8_t>& bytes() const { return bytes_; }
  [[nodiscard]] int processor() const { return processor_; }
  [[nodiscard]] bool is_float() const { return is_float_; }
  [[nodiscard]] double scale() const { return scale_; }
  [[nodiscard]] std::size_t points() const { return points_; }
  [[nodiscard]] std::size_t analog_words() const { return analog_words_; }
  [[nodiscard]] std::size_t frames() const { return frames_; }
  [[nodiscard]] std::size_t word_bytes() const { return is_float_ ? 4 : 2; }
  [[nodiscard]] std::size_t data_start() const { return data_start_; }
  [[nodiscard]] std::size_t data_end() const { return data_start_ + frames_ * frame_bytes_; }

  // Bytes from the first parameter block up to the data start.
  [[nodiscard]] std::vector<std::uint8_t> parameter_section() const {
    return {bytes_.begin() + static_cast<std::ptrdiff_t>(parameter_start_),
            bytes_.begin() + static_cast<std::ptrdiff_t>(data_start_)};
  }
  // The analog measurements of every frame, concatenated as stored.
  [[nodiscard]] std::vector<std::uint8_t> analog_block() const {
    std::vector<std::uint8_t> out;
    for (std::size_t f = 0; f < frames_; ++f) {
      const std::size_t begin = point_offset(f, points_);
      out.insert(
          out.end(), bytes_.begin() + static_cast<std::ptrdiff_t>(begin),
          bytes_.begin() + static_cast<std::ptrdiff_t>(begin + analog_words_ * word_bytes()));
    }
    return out;
  }

  // Byte offset of point p of frame f (p == points(): the frame's analog data).
  [[nodiscard]] std::size_t point_offset(std::size_t f, std::size_t p) const {
    return data_start_ + f * frame_bytes_ + p * 4 * word_bytes();
  }
  // Word k (0..3) of point p of frame f: X, Y, Z in the file's unit (scaled for int16) and the
  // 4th word as stored (a number; negative = invalid).
  [[nodiscard]] double point_word(std::size_t f, std::size_t p, std::size_t k) const {
    const std::size_t at = point_offset(f, p) + k * word_bytes();
    if (is_float_) return real(at);
    const auto raw = static_cast<std::int16_t>(u16(at));
    return k < 3 ? raw * scale_ : static_cast<double>(raw);
  }

  // Number of strings / entries of a parameter, for presence checks.
  [[nodiscard]] bool has_group(const std::string& group) const {
    for (const Entry& e : entries_) {
      if (e.is_group && same(e.name, group)) return true;
    }
    return false;
  }
  [[nodiscard]] std::optional<double> parameter_number(const std::string& group,
                                                       const std::string& name) const {
    const Entry* e = find(group, name);
    if (e == nullptr) return std::nullopt;
    if (e->type == 2) return static_cast<std::int16_t>(u16(e->data));
    if (e->type == 4) return real(e->data);
    if (e->type == 1) return bytes_[e->data];
    return std::nullopt;
  }

 private:
  struct Entry {
    bool is_group = false;
    int id = 0;
    std::string name;
    int type = 0;
    std::size_t data = 0;
  };

  static bool same(const std::string& a, const std::string& b) {
    if (a.size() != b.size()) return false;
    for (std::size_t i = 0; i < a.size(); ++i) {
      if (std::toupper(static_cast<unsigned char>(a[i])) !=
          std::toupper(static_cast<unsigned char>(b[i]))) {
        return false;
      }
    }
    return true;
  }

  [[nodiscard]] std::uint16_t u16(std::size_t at) const {
    const std::uint16_t a = bytes_[at];
    const std::uint16_t b = bytes_[at + 1];
    return processor_ == 86 ? static_cast<std::uint16_t>(a << 8 | b)
                            : static_cast<std::uint16_t>(b << 8 | a);
  }
  [[nodiscard]] double real(std::size_t at) const {
    const std::uint32_t b0 = bytes_[at];
    const std::uint32_t b1 = bytes_[at + 1];
    const std::uint32_t b2 = bytes_[at + 2];
    const std::uint32_t b3 = bytes_[at + 3];
    if (processor_ == 86) return std::bit_cast<float>(b0 << 24 | b1 << 16 | b2 << 8 | b3);
    if (processor_ == 84) return std::bit_cast<float>(b3 << 24 | b2 << 16 | b1 << 8 | b0);
    // DEC: exponent 0 is zero; otherwise the permuted bits as IEEE, divided by 4.
    if (((b1 & 0x7f) << 1 | b0 >> 7) == 0) return 0.0;
    return std::bit_cast<float>(b1 << 24 | b0 << 16 | b3 << 8 | b2) / 4.0;
  }

  void walk_parameters() {
    std::size_t at = parameter_start_ + 4;
    while (at + 2 <= bytes_.size()) {
      const int length = std::abs(static_cast<int>(static_cast<std::int8_t>(bytes_[at])));
      const int id = static_cast<std::int8_t>(bytes_[at + 1]);
      if (length == 0 || at + 4 + static_cast<std::size_t>(length) > bytes_.size()) return;
      Entry e;
      e.is_group = id < 0;
      e.id = id < 0 ? -id : id;
      e.name.assign(reinterpret_cast<const char*>(&bytes_[at + 2]),
                    static_cast<std::size_t>(length));
      const std::size_t offset_at = at + 2 + static_cast<std::size_t>(length);
      const std::size_t offset = u16(offset_at);
      if (!e.is_group && offset_at + 4 <= bytes_.size()) {
        e.type = static_cast<std::int8_t>(bytes_[offset_at + 2]);
        e.data = offset_at + 4 + bytes_[offset_at + 3];
      }
      entries_.push_back(e);
      if (offset == 0) return;
      at = offset_at + offset;
    }
  }

  [[nodiscard]] const Entry* find(const std::string& group, const std::string& name) const {
    int group_id = 0;
    for (const Entry& e : entries_) {
      if (e.is_group && same(e.name, group)) group_id = e.id;
    }
    for (const Entry& e : entries_) {
      if (!e.is_group && e.id == group_id && same(e.name, name)) return &e;
    }
    return nullptr;
  }
  [[nodiscard]] std::optional<double> parameter_real(const std::string& group,
                                                     const std::string& name) const {
    const Entry* e = find(group, name);
    if (e == nullptr || e->type != 4) return std::nullopt;
    return real(e->data);
  }
  [[nodiscard]] std::optional<std::size_t> parameter_u16(const std::string& group,
                                                         const std::string& name) const {
    const Entry* e = find(group, name);
    if (e == nullptr || e->type != 2 || u16(e->data) == 0) return std::nullopt;
    return u16(e->data);
  }

  std::vector<std::uint8_t> bytes_;
  std::vector<Entry> entries_;
  bool ok_ = false;
  int processor_ = 0;
  std::size_t parameter_start_ = 0;
  std::size_t data_start_ = 0;
  std::size_t points_ = 0;
  std::size_t analog_words_ = 0;
  std::size_t frames_ = 0;
  std::size_t frame_bytes_ = 0;
  double scale_ = 0.0;
  bool is_float_ = false;
};

}  // namespace markerfill::testing
