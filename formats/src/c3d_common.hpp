#pragma once

// C3D facts shared by the reader and the writer. Internal to markerfill_formats.
//
// File layout (C3D User Guide, c3d.org): 512-byte blocks. Block 1 is the header (256 16-bit
// words). The parameter section starts at the block named by header byte 1; its 4-byte preamble
// holds the number of parameter blocks (byte 3) and the processor type (byte 4: 84 Intel,
// 85 DEC, 86 MIPS), which fixes how every integer and float in the file is encoded. The 3D /
// analog data start at the block given by POINT:DATA_START (header word 9 as a fallback).

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "markerfill/formats/result.hpp"
#include "markerfill/formats/trial.hpp"

namespace markerfill::formats::detail {

inline constexpr std::size_t kC3dBlockBytes = 512;
inline constexpr std::uint8_t kC3dHeaderKey = 0x50;

enum class C3dProcessor : std::uint8_t { intel = 84, dec = 85, mips = 86 };

const char* processor_name(C3dProcessor processor);

// A DEC (VAX F-floating) number from its two 16-bit words as the file stores them (the first
// word holds sign, exponent and the high fraction bits). VAX F has the IEEE single layout but
// an exponent bias of 128 and a hidden bit worth 0.5, i.e. value = 1.f · 2^(e−129); e = 0 is 0.
double vax_float_to_double(std::uint16_t high_word, std::uint16_t low_word);

// Reads integers and floats from a byte buffer using one processor's encoding. Callers check
// bounds with has() first.
class C3dDecoder {
 public:
  C3dDecoder(std::span<const std::uint8_t> bytes, C3dProcessor processor)
      : bytes_(bytes), processor_(processor) {}

  [[nodiscard]] bool has(std::size_t offset, std::size_t count) const {
    return offset <= bytes_.size() && count <= bytes_.size() - offset;
  }
  [[nodiscard]] std::uint8_t u8(std::size_t offset) const { return bytes_[offset]; }
  [[nodiscard]] std::int8_t i8(std::size_t offset) const {
    return static_cast<std::int8_t>(bytes_[offset]);
  }
  [[nodiscard]] std::uint16_t u16(std::size_t offset) const;
  [[nodiscard]] std::int16_t i16(std::size_t offset) const {
    return static_cast<std::int16_t>(u16(offset));
  }
  [[nodiscard]] double f32(std::size_t offset) const;

  [[nodiscard]] std::span<const std::uint8_t> bytes() const { return bytes_; }
  [[nodiscard]] C3dProcessor processor() const { return processor_; }

 private:
  std::span<const std::uint8_t> bytes_;
  C3dProcessor processor_;
};

enum class C3dType : std::int8_t { character = -1, byte = 1, int16 = 2, real = 4 };

struct C3dParameter {
  std::string group;  // group name as stored (lookups ignore case)
  std::string name;
  C3dType type = C3dType::byte;
  std::vector<std::uint8_t> dimensions;
  std::size_t element_count = 1;  // product of dimensions (1 for a scalar)
  std::size_t data_offset = 0;    // byte offset of the first element in the file
};

// The parameter section, decoded far enough to look parameters up by group and name.
class C3dParameters {
 public:
  // Walks the group / parameter chain from byte `section_start` (the start of the first
  // parameter block). Every entry is located through its "offset to next" field, never through
  // its description length (some writers omit the description length byte).
  static Result<C3dParameters> parse(const C3dDecoder& decoder, std::size_t section_start,
                                     std::string_view source_name);

  [[nodiscard]] const C3dParameter* find(std::string_view group, std::string_view name) const;
  [[nodiscard]] const std::vector<C3dParameter>& all() const { return parameters_; }

  // Element `index` as a number: byte → 0..255, int16 → signed, real → float value.
  [[nodiscard]] std::optional<double> number(const C3dParameter& parameter,
                                             std::size_t index = 0) const;
  // Like number() but an int16 element is read as unsigned 0..65535 (counts such as
  // POINT:FRAMES and POINT:DATA_START, which writers store in a 16-bit word past 32767).
  [[nodiscard]] std::optional<double> unsigned_number(const C3dParameter& parameter,
                                                      std::size_t index = 0) const;
  // A character parameter as strings: dimension 1 is the string length, the others count the
  // strings. Trailing spaces / NULs are trimmed.
  [[nodiscard]] std::vector<std::string> strings(const C3dParameter& parameter) const;

 private:
  explicit C3dParameters(const C3dDecoder& decoder) : decoder_(decoder) {}

  C3dDecoder decoder_;
  std::vector<C3dParameter> parameters_;
};

// Writes integers and floats into a byte buffer in one processor's encoding (the inverse of
// C3dDecoder). Callers check bounds.
class C3dEncoder {
 public:
  explicit C3dEncoder(C3dProcessor processor) : processor_(processor) {}
  void u16(std::span<std::uint8_t> bytes, std::size_t offset, std::uint16_t value) const;
  void i16(std::span<std::uint8_t> bytes, std::size_t offset, std::int16_t value) const {
    u16(bytes, offset, static_cast<std::uint16_t>(value));
  }
  // `value` must be finite. For DEC, magnitudes below the VAX F range (about 2.9e-39) become 0
  // and above it (about 1.7e38) are clamped to the largest VAX F number.
  void f32(std::span<std::uint8_t> bytes, std::size_t offset, float value) const;

 private:
  C3dProcessor processor_;
};

// Where a C3D file keeps its 3D points, as the reader found it (what the carry-through writer
// patches). Offsets are in bytes from the start of the file.
struct C3dLayout {
  C3dProcessor processor = C3dProcessor::intel;
  bool float_storage = true;
  double scale = -1.0;  // POINT:SCALE as used by the reader (negative for float storage)
  std::size_t point_count = 0;
  std::size_t analog_words_per_frame = 0;
  std::size_t data_offset = 0;
  std::size_t frame_bytes = 0;
  std::size_t frame_count = 0;
};

struct C3dParsed {
  Trial trial;
  C3dLayout layout;
};

// parse_c3d (default ReadOptions, no copy of the bytes into the trial) that also reports the
// layout of the data section.
Result<C3dParsed> parse_c3d_layout(std::span<const std::uint8_t> bytes,
                                   std::string_view source_name);

// Little-endian (Intel) encoding helpers for the writer.
void put_u8(std::vector<std::uint8_t>& out, std::uint8_t value);
void put_u16_le(std::vector<std::uint8_t>& out, std::uint16_t value);
void put_f32_le(std::vector<std::uint8_t>& out, float value);
void set_u16_le(std::vector<std::uint8_t>& out, std::size_t offset, std::uint16_t value);
void set_f32_le(std::vector<std::uint8_t>& out, std::size_t offset, float value);

// The minimal Intel float C3D of write_c3d in pieces, for a file written as its frames arrive.
// The header block and parameter section of `layout` (labels, rate, units, first frame) with
// `frames` frames; with `room_for_any_frame_count` the section is sized so that the preamble of
// every frame count has the same length (it can be rewritten in place once the count is known).
Result<std::vector<std::uint8_t>> encode_c3d_preamble(const Trial& layout, std::uint64_t frames,
                                                      double residual_step,
                                                      bool room_for_any_frame_count,
                                                      std::string_view name);
// The residual quantum (|POINT:SCALE|) write_c3d uses for `trial` when its largest known
// residual is `max_residual`.
double c3d_residual_step(const Trial& trial, double max_residual);
// Appends the point words of every frame of `rows` (residuals clamped to 255 steps).
Result<void> append_c3d_points(const Trial& rows, double residual_step,
                               std::vector<std::uint8_t>& out, std::string_view name);

}  // namespace markerfill::formats::detail
