#pragma once

// Little-endian field access on unaligned byte buffers (internal to the protocol library).

#include <bit>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <string_view>
#include <type_traits>

namespace markerfill::protocol::detail {

template <typename U>
[[nodiscard]] U load_unsigned_le(const std::byte* p) {
  static_assert(std::is_unsigned_v<U>);
  U value = 0;
  for (std::size_t i = 0; i < sizeof(U); ++i) {
    value =
        static_cast<U>(value | (static_cast<U>(std::to_integer<std::uint8_t>(p[i])) << (8 * i)));
  }
  return value;
}

template <typename U>
void store_unsigned_le(std::byte* p, U value) {
  static_assert(std::is_unsigned_v<U>);
  for (std::size_t i = 0; i < sizeof(U); ++i) {
    p[i] = static_cast<std::byte>((value >> (8 * i)) & 0xFFu);
  }
}

[[nodiscard]] inline std::uint8_t load_u8(const std::byte* p) {
  return std::to_integer<std::uint8_t>(*p);
}
[[nodiscard]] inline std::uint16_t load_u16(const std::byte* p) {
  return load_unsigned_le<std::uint16_t>(p);
}
[[nodiscard]] inline std::uint32_t load_u32(const std::byte* p) {
  return load_unsigned_le<std::uint32_t>(p);
}
[[nodiscard]] inline std::uint64_t load_u64(const std::byte* p) {
  return load_unsigned_le<std::uint64_t>(p);
}
[[nodiscard]] inline std::int64_t load_i64(const std::byte* p) {
  return static_cast<std::int64_t>(load_u64(p));
}

inline void store_u8(std::byte* p, std::uint8_t v) {
  *p = static_cast<std::byte>(v);
}
inline void store_u16(std::byte* p, std::uint16_t v) {
  store_unsigned_le(p, v);
}
inline void store_u32(std::byte* p, std::uint32_t v) {
  store_unsigned_le(p, v);
}
inline void store_u64(std::byte* p, std::uint64_t v) {
  store_unsigned_le(p, v);
}
inline void store_i64(std::byte* p, std::int64_t v) {
  store_u64(p, static_cast<std::uint64_t>(v));
}

// Bulk copies of IEEE-754 arrays; a plain memcpy on little-endian hosts. Bit patterns
// (including NaN payloads) are preserved exactly.
template <typename F, typename U>
void load_float_array_le(const std::byte* src, F* dst, std::size_t count) {
  static_assert(sizeof(F) == sizeof(U));
  if constexpr (std::endian::native == std::endian::little) {
    if (count != 0) std::memcpy(dst, src, count * sizeof(F));
  } else {
    for (std::size_t i = 0; i < count; ++i) {
      dst[i] = std::bit_cast<F>(load_unsigned_le<U>(src + i * sizeof(F)));
    }
  }
}

template <typename F, typename U>
void store_float_array_le(std::byte* dst, const F* src, std::size_t count) {
  static_assert(sizeof(F) == sizeof(U));
  if constexpr (std::endian::native == std::endian::little) {
    if (count != 0) std::memcpy(dst, src, count * sizeof(F));
  } else {
    for (std::size_t i = 0; i < count; ++i) {
      store_unsigned_le<U>(dst + i * sizeof(F), std::bit_cast<U>(src[i]));
    }
  }
}

// Writes magic, version, type, flags, total length, stream name and zero padding into
// out[0, body_offset_for(stream.size())). Precondition: out is large enough, stream valid.
void write_header(std::byte* out, std::uint8_t type, std::uint8_t flags, std::uint32_t total_length,
                  std::string_view stream);

}  // namespace markerfill::protocol::detail
