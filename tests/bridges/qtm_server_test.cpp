// QtmServer (the server behind `markerfill serve qtm`) over real loopback sockets: a client that
// asks for frames and never reads loses frames (counted) while a reading client gets every
// frame in order, on time; rate options thin the stream.
#include "qtm_server.hpp"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstring>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "markerfill/bridges/qtm_protocol.hpp"

namespace markerfill::clients {
namespace {

using namespace std::chrono_literals;
namespace qtm = bridges::qtm;

int connect_to(std::uint16_t port, int receive_buffer_bytes = 0) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (receive_buffer_bytes > 0) {
    setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &receive_buffer_bytes, sizeof receive_buffer_bytes);
  }
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(port);
  if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    close(fd);
    return -1;
  }
  timeval timeout{0, 200000};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
  return fd;
}

bool send_command(int fd, const std::string& text) {
  std::vector<std::byte> packet;
  qtm::encode_text_packet(qtm::PacketType::command, text, packet);
  return send(fd, packet.data(), packet.size(), 0) == static_cast<ssize_t>(packet.size());
}

// Reads packets until `stop` says so or nothing arrives for `idle`; returns the frame numbers
// of the data packets, and the text of command packets in `texts`.
std::vector<std::uint32_t> read_frames(int fd, std::chrono::milliseconds idle,
                                       std::size_t want_frames,
                                       std::vector<std::string>* texts = nullptr,
                                       std::atomic<std::size_t>* progress = nullptr) {
  std::vector<std::uint32_t> frames;
  std::vector<std::byte> buffer(1 << 22);
  std::size_t used = 0;
  auto last = std::chrono::steady_clock::now();
  while (frames.size() < want_frames && std::chrono::steady_clock::now() - last < idle) {
    const ssize_t n = recv(fd, buffer.data() + used, buffer.size() - used, 0);
    if (n == 0) break;
    if (n < 0) continue;
    last = std::chrono::steady_clock::now();
    used += static_cast<std::size_t>(n);
    std::size_t at = 0;
    while (true) {
      const auto next =
          qtm::next_packet(std::span<const std::byte>(buffer).subspan(at, used - at), 1U << 22);
      if (!next || !next->has_value()) break;
      if ((*next)->type == qtm::PacketType::data) {
        const auto f = qtm::decode_data(**next);
        if (f) frames.push_back(f->frame_number);
        if (progress != nullptr) progress->store(frames.size());
      } else if (texts != nullptr && (*next)->type == qtm::PacketType::command) {
        if (const auto t = qtm::packet_text(**next)) texts->push_back(*t);
      }
      at += (*next)->size_bytes;
    }
    std::memmove(buffer.data(), buffer.data() + at, used - at);
    used -= at;
  }
  return frames;
}

std::shared_ptr<const QtmFrame> big_frame(std::uint32_t number, std::size_t markers) {
  auto f = std::make_shared<QtmFrame>();
  f->frame_number = number;
  f->xyz_mm.assign(3 * markers, static_cast<float>(number));
  f->residual_mm.assign(markers, 0.5F);
  return f;
}

// The next packet on `fd` within about a second, whole (header included).
std::optional<std::vector<std::byte>> next_packet_on(int fd, std::vector<std::byte>& pending) {
  const auto deadline = std::chrono::steady_clock::now() + 2s;
  while (std::chrono::steady_clock::now() < deadline) {
    const auto next = qtm::next_packet(pending, 1U << 22);
    if (next && next->has_value()) {
      const std::size_t size = (*next)->size_bytes;
      std::vector<std::byte> packet(pending.begin(), pending.begin() + static_cast<long>(size));
      pending.erase(pending.begin(), pending.begin() + static_cast<long>(size));
      return packet;
    }
    std::byte chunk[65536];
    const ssize_t n = recv(fd, chunk, sizeof chunk, 0);
    if (n == 0) return std::nullopt;
    if (n > 0) pending.insert(pending.end(), chunk, chunk + n);
  }
  return std::nullopt;
}

qtm::Packet as_packet(const std::vector<std::byte>& bytes) {
  return **qtm::next_packet(bytes, 1U << 22);
}

TEST(QtmServer, AnswersStateParametersCurrentFrameAndQuit) {
  QtmServer server(QtmServerOptions{});
  ASSERT_TRUE(server.start("127.0.0.1", 0));
  const int fd = connect_to(server.port());
  ASSERT_GE(fd, 0);
  std::vector<std::byte> pending;
  auto expect_text = [&](qtm::PacketType type, const std::string& text) {
    const auto p = next_packet_on(fd, pending);
    ASSERT_TRUE(p);
    EXPECT_EQ(as_packet(*p).type, type);
    EXPECT_EQ(*qtm::packet_text(as_packet(*p)), text);
  };
  auto expect_event = [&](qtm::Event event) {
    const auto p = next_packet_on(fd, pending);
    ASSERT_TRUE(p);
    const auto e = qtm::decode_event(as_packet(*p));
    ASSERT_TRUE(e);
    EXPECT_EQ(*e, event);
  };
  expect_text(qtm::PacketType::command, "QTM RT Interface connected");
  ASSERT_TRUE(send_command(fd, "GetState"));
  expect_event(qtm::Event::connected);
  ASSERT_TRUE(send_command(fd, "GetCurrentFrame 3D"));
  {
    const auto p = next_packet_on(fd, pending);
    ASSERT_TRUE(p);
    EXPECT_EQ(as_packet(*p).type, qtm::PacketType::no_more_data);
  }
  server.publish_parameters({"a", "b"}, 100.0);
  expect_event(qtm::Event::capture_started);
  server.publish_frame(big_frame(77, 2));
  std::this_thread::sleep_for(100ms);
  ASSERT_TRUE(send_command(fd, "GetCurrentFrame 3DRes"));
  {
    const auto p = next_packet_on(fd, pending);
    ASSERT_TRUE(p);
    const auto f = qtm::decode_data(as_packet(*p));
    ASSERT_TRUE(f);
    EXPECT_EQ(f->frame_number, 77u);
    EXPECT_TRUE(f->has_residual);
    EXPECT_EQ(f->xyz_mm, std::vector<float>(6, 77.0F));
  }
  ASSERT_TRUE(send_command(fd, "GetParameters 3D"));
  {
    const auto p = next_packet_on(fd, pending);
    ASSERT_TRUE(p);
    const auto parameters = qtm::parse_parameters_xml(*qtm::packet_text(as_packet(*p)));
    ASSERT_TRUE(parameters);
    EXPECT_EQ(parameters->labels, (std::vector<std::string>{"a", "b"}));
  }
  ASSERT_TRUE(send_command(fd, "StreamFrames AllFrames 6D"));
  expect_text(qtm::PacketType::error, "Component 6D is not available");
  ASSERT_TRUE(send_command(fd, "ByteOrder"));
  expect_text(qtm::PacketType::command, "Byte order is little endian");
  server.publish_end();
  expect_event(qtm::Event::capture_stopped);
  ASSERT_TRUE(send_command(fd, "Quit"));
  expect_text(qtm::PacketType::command, "Bye bye");
  EXPECT_FALSE(next_packet_on(fd, pending));  // closed by the server
  close(fd);
  server.stop();
  EXPECT_EQ(server.counters().commands_refused.load(), 1u);
}

TEST(QtmServer, AMalformedPacketIsAnsweredAndTheConnectionClosed) {
  QtmServer server(QtmServerOptions{});
  ASSERT_TRUE(server.start("127.0.0.1", 0));
  const int fd = connect_to(server.port());
  ASSERT_GE(fd, 0);
  std::vector<std::byte> pending;
  ASSERT_TRUE(next_packet_on(fd, pending));  // the greeting
  const std::uint32_t bogus[2] = {3, 1};     // a size below the header
  ASSERT_EQ(send(fd, bogus, sizeof bogus, 0), static_cast<ssize_t>(sizeof bogus));
  const auto p = next_packet_on(fd, pending);
  ASSERT_TRUE(p);
  EXPECT_EQ(as_packet(*p).type, qtm::PacketType::error);
  EXPECT_FALSE(next_packet_on(fd, pending));
  close(fd);
  // The server still accepts clients.
  const int again = connect_to(server.port());
  ASSERT_GE(again, 0);
  EXPECT_TRUE(next_packet_on(again, pending));
  close(again);
  server.stop();
  EXPECT_EQ(server.counters().malformed.load(), 1u);
}

TEST(QtmServer, ASilentClientLosesFramesWithoutDelayingAReadingOne) {
  QtmServerOptions options;
  options.queue_frames = 4;
  QtmServer server(options);
  ASSERT_TRUE(server.start("127.0.0.1", 0));
  constexpr std::size_t markers = 10000;  // 280 kB per frame with 3D and 3DRes
  constexpr std::uint32_t frames = 120;
  std::vector<std::string> labels;
  for (std::size_t k = 0; k < markers; ++k)
    labels.push_back(std::string(1, 'm').append(std::to_string(k)));
  server.publish_parameters(labels, 100.0);

  const int silent = connect_to(server.port(), 4096);
  ASSERT_GE(silent, 0);
  ASSERT_TRUE(send_command(silent, "StreamFrames AllFrames 3D 3DRes"));
  const int reader = connect_to(server.port());
  ASSERT_GE(reader, 0);
  ASSERT_TRUE(send_command(reader, "StreamFrames AllFrames 3D 3DRes"));
  std::this_thread::sleep_for(300ms);  // both StreamFrames reached the server

  // Each frame goes out once the reader has the one before (at most 5 s later): the reader
  // is never behind, however slow the machine, while the silent client's queue overflows.
  std::vector<std::uint32_t> got;
  std::atomic<std::size_t> progress{0};
  std::thread reading([&] { got = read_frames(reader, 5s, frames, nullptr, &progress); });
  for (std::uint32_t i = 0; i < frames; ++i) {
    server.publish_frame(big_frame(i, markers));
    const auto deadline = std::chrono::steady_clock::now() + 5s;
    while (progress.load() <= i && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(1ms);
    }
  }
  reading.join();
  const std::uint64_t dropped = server.counters().frames_dropped.load();
  const std::uint64_t sent = server.counters().frames_sent.load();
  close(silent);
  close(reader);
  server.stop();
  // The reader got every frame, in order; the silent client's queue overflowed.
  ASSERT_EQ(got.size(), frames);
  for (std::uint32_t i = 0; i < frames; ++i) EXPECT_EQ(got[i], i);
  EXPECT_GT(dropped, 0u);
  EXPECT_EQ(sent + dropped, 2u * frames);
}

TEST(QtmServer, FrequencyDivisorAndFrequencyThinTheStream) {
  QtmServer server(QtmServerOptions{});
  ASSERT_TRUE(server.start("127.0.0.1", 0));
  server.publish_parameters({"a", "b"}, 240.0);
  const int divisor = connect_to(server.port());
  const int frequency = connect_to(server.port());
  ASSERT_GE(divisor, 0);
  ASSERT_GE(frequency, 0);
  ASSERT_TRUE(send_command(divisor, "Version 1.25"));
  ASSERT_TRUE(send_command(divisor, "StreamFrames FrequencyDivisor:4 3D"));
  ASSERT_TRUE(send_command(frequency, "StreamFrames Frequency:60 3DNoLabels"));
  std::this_thread::sleep_for(300ms);
  for (std::uint32_t i = 0; i < 40; ++i) server.publish_frame(big_frame(i, 2));
  std::vector<std::string> texts;
  const std::vector<std::uint32_t> every_4th = read_frames(divisor, 2s, 10, &texts);
  const std::vector<std::uint32_t> at_60 = read_frames(frequency, 2s, 10);
  close(divisor);
  close(frequency);
  server.stop();
  const std::vector<std::uint32_t> expected = {0, 4, 8, 12, 16, 20, 24, 28, 32, 36};
  EXPECT_EQ(every_4th, expected);
  EXPECT_EQ(at_60, expected);  // 240 Hz / 60 Hz
  ASSERT_EQ(texts.size(), 2u);
  EXPECT_EQ(texts[0], "QTM RT Interface connected");
  EXPECT_EQ(texts[1], "Version set to 1.25");
}

}  // namespace
}  // namespace markerfill::clients
