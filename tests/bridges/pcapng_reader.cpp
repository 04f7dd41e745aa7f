#include "pcapng_reader.hpp"

#include <cstring>
#include <fstream>
#include <iterator>

namespace markerfill::bridges::testing {

namespace {

constexpr std::uint32_t section_header_block = 0x0A0D0D0A;
constexpr std::uint32_t interface_description_block = 1;
constexpr std::uint32_t simple_packet_block = 3;
constexpr std::uint32_t enhanced_packet_block = 6;
constexpr std::uint32_t byte_order_magic = 0x1A2B3C4D;

std::uint32_t swap32(std::uint32_t v) {
  return (v >> 24) | ((v >> 8) & 0xff00) | ((v << 8) & 0xff0000) | (v << 24);
}
std::uint16_t swap16(std::uint16_t v) {
  return static_cast<std::uint16_t>((v >> 8) | (v << 8));
}

std::uint16_t big16(const unsigned char* p) {
  return static_cast<std::uint16_t>((p[0] << 8) | p[1]);
}
std::uint32_t big32(const unsigned char* p) {
  return (static_cast<std::uint32_t>(p[0]) << 24) | (static_cast<std::uint32_t>(p[1]) << 16) |
         (static_cast<std::uint32_t>(p[2]) << 8) | p[3];
}

// The IPv4 packet inside a link-layer frame, or nullptr.
const unsigned char* ip_start(std::uint16_t link_type, const unsigned char* frame,
                              std::size_t length, std::size_t& ip_length) {
  std::size_t offset = 0;
  std::uint16_t ether_type = 0;
  if (link_type == 1) {  // Ethernet
    if (length < 14) return nullptr;
    offset = 12;
    ether_type = big16(frame + offset);
    offset += 2;
    while (ether_type == 0x8100 && length >= offset + 4) {  // 802.1Q tag
      ether_type = big16(frame + offset + 2);
      offset += 4;
    }
  } else if (link_type == 113) {  // Linux cooked capture
    if (length < 16) return nullptr;
    ether_type = big16(frame + 14);
    offset = 16;
  } else if (link_type == 101 || link_type == 228) {  // raw IP / raw IPv4
    ether_type = 0x0800;
  } else {
    return nullptr;
  }
  if (ether_type != 0x0800 || length < offset + 20) return nullptr;
  ip_length = length - offset;
  return frame + offset;
}

}  // namespace

std::optional<std::vector<UdpDatagram>> read_pcapng_udp(const std::filesystem::path& path,
                                                        std::string& problem) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    problem = "cannot open " + path.string();
    return std::nullopt;
  }
  const std::vector<unsigned char> file((std::istreambuf_iterator<char>(in)),
                                        std::istreambuf_iterator<char>());
  std::vector<UdpDatagram> out;
  std::vector<std::uint16_t> link_types;
  bool swapped = false;
  std::size_t offset = 0;
  auto u32 = [&](std::size_t at) {
    std::uint32_t v = 0;
    std::memcpy(&v, file.data() + at, 4);
    return swapped ? swap32(v) : v;
  };
  auto u16 = [&](std::size_t at) {
    std::uint16_t v = 0;
    std::memcpy(&v, file.data() + at, 2);
    return swapped ? swap16(v) : v;
  };
  while (offset + 12 <= file.size()) {
    std::uint32_t type = 0;
    std::memcpy(&type, file.data() + offset, 4);
    if (type == section_header_block) {
      std::uint32_t magic = 0;
      std::memcpy(&magic, file.data() + offset + 8, 4);
      if (magic == byte_order_magic) {
        swapped = false;
      } else if (magic == swap32(byte_order_magic)) {
        swapped = true;
      } else {
        problem = "bad byte-order magic";
        return std::nullopt;
      }
      link_types.clear();
    } else {
      type = u32(offset);
    }
    const std::uint32_t total = u32(offset + 4);
    if (total < 12 || total % 4 != 0 || offset + total > file.size()) {
      problem = "block at " + std::to_string(offset) + " has a bad length";
      return std::nullopt;
    }
    const std::size_t body = offset + 8;
    const std::size_t body_length = total - 12;
    if (type == interface_description_block && body_length >= 8) {
      link_types.push_back(u16(body));
    } else if ((type == enhanced_packet_block && body_length >= 20) ||
               (type == simple_packet_block && body_length >= 4)) {
      std::uint32_t interface = 0;
      std::uint64_t time = 0;
      std::size_t captured = 0;
      std::size_t data = 0;
      if (type == enhanced_packet_block) {
        interface = u32(body);
        time = (static_cast<std::uint64_t>(u32(body + 4)) << 32) | u32(body + 8);
        captured = u32(body + 12);
        data = body + 20;
      } else {
        captured = std::min<std::size_t>(u32(body), body_length - 4);
        data = body + 4;
      }
      if (interface >= link_types.size() || data + captured > body + body_length) {
        problem = "packet block at " + std::to_string(offset) + " is inconsistent";
        return std::nullopt;
      }
      std::size_t ip_length = 0;
      const unsigned char* ip =
          ip_start(link_types[interface], file.data() + data, captured, ip_length);
      if (ip != nullptr && (ip[0] >> 4) == 4 && ip[9] == 17) {
        const std::size_t header = static_cast<std::size_t>(ip[0] & 0x0f) * 4;
        const std::size_t total_ip = std::min<std::size_t>(big16(ip + 2), ip_length);
        const bool fragment = (big16(ip + 6) & 0x3fff) != 0;
        if (!fragment && header >= 20 && total_ip >= header + 8) {
          const unsigned char* udp = ip + header;
          const std::size_t udp_length = std::min<std::size_t>(big16(udp + 4), total_ip - header);
          if (udp_length >= 8) {
            UdpDatagram d;
            d.timestamp_us = time;
            d.source_ip = big32(ip + 12);
            d.destination_ip = big32(ip + 16);
            d.source_port = big16(udp);
            d.destination_port = big16(udp + 2);
            const auto* payload = reinterpret_cast<const std::byte*>(udp + 8);
            d.payload.assign(payload, payload + (udp_length - 8));
            out.push_back(std::move(d));
          }
        }
      }
    }
    offset += total;
  }
  return out;
}

}  // namespace markerfill::bridges::testing
