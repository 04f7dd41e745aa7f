#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <string_view>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "markerfill/protocol/codec.hpp"
#include "markerfill/protocol/topic.hpp"

namespace markerfill::clients::testing {

// Binds to an ephemeral loopback port and returns the endpoint actually bound.
inline std::string bind_loopback(zmq::socket_t& socket) {
  socket.bind("tcp://127.0.0.1:*");
  return socket.get(zmq::sockopt::last_endpoint);
}

// Waits (bounded) until an XPUB socket has seen a subscription to `prefix`, so that what is
// published next reaches the subscriber (no slow-joiner loss).
inline bool wait_for_subscription(zmq::socket_t& xpub, std::string_view prefix,
                                  std::chrono::milliseconds limit = std::chrono::seconds(10)) {
  xpub.set(zmq::sockopt::rcvtimeo, 100);
  const auto deadline = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < deadline) {
    zmq::message_t message;
    if (!xpub.recv(message, zmq::recv_flags::none)) continue;
    const std::string_view bytes(static_cast<const char*>(message.data()), message.size());
    if (!bytes.empty() && bytes[0] == '\x01' && bytes.substr(1) == prefix) return true;
  }
  return false;
}

inline void publish_raw(zmq::socket_t& pub, std::string_view topic,
                        const std::vector<std::byte>& payload) {
  pub.send(zmq::const_buffer(topic.data(), topic.size()), zmq::send_flags::sndmore);
  pub.send(zmq::const_buffer(payload.data(), payload.size()), zmq::send_flags::none);
}

// Encodes and publishes under the topic the daemon would use.
inline void publish(zmq::socket_t& pub, const protocol::Message& message) {
  std::vector<std::byte> bytes;
  ASSERT_TRUE(protocol::encode(message, bytes).ok());
  const protocol::DecodeResult<protocol::MessageHeader> header = protocol::peek_header(bytes);
  ASSERT_TRUE(header.ok());
  publish_raw(pub, protocol::publish_topic(*header), bytes);
}

// A fresh directory for one test's files, removed with the object.
class TempDir {
 public:
  TempDir() {
    const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = std::filesystem::temp_directory_path() /
            ("markerfill_stream_" + std::string(info->test_suite_name()) + "_" + info->name() +
             "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  [[nodiscard]] std::filesystem::path file(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

// Lines of stderr written while `run` executes (gtest capture of fd 2).
template <class F>
std::vector<std::string> stderr_lines_of(F&& run) {
  ::testing::internal::CaptureStderr();
  run();
  const std::string text = ::testing::internal::GetCapturedStderr();
  std::vector<std::string> lines;
  std::size_t begin = 0;
  while (begin < text.size()) {
    std::size_t end = text.find('\n', begin);
    if (end == std::string::npos) end = text.size();
    lines.push_back(text.substr(begin, end - begin));
    begin = end + 1;
  }
  return lines;
}

}  // namespace markerfill::clients::testing
