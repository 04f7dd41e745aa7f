#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

// A small pcapng reader (enough of the pcapng specification for recorded sessions): section
// header, interface description and enhanced / simple packet blocks, both byte orders;
// Ethernet (with 802.1Q tags), raw IPv4 and Linux cooked captures; IPv4 UDP datagrams only.
namespace markerfill::bridges::testing {

struct UdpDatagram {
  std::uint64_t timestamp_us = 0;  // interface time units as microseconds (the default unit)
  std::uint32_t source_ip = 0;     // host order, e.g. 0xC0A8006A = 192.168.0.106
  std::uint16_t source_port = 0;
  std::uint32_t destination_ip = 0;
  std::uint16_t destination_port = 0;
  std::vector<std::byte> payload;
};

// Every UDP datagram of the file in capture order; nullopt (and `problem`) when unreadable.
std::optional<std::vector<UdpDatagram>> read_pcapng_udp(const std::filesystem::path& path,
                                                        std::string& problem);

}  // namespace markerfill::bridges::testing
