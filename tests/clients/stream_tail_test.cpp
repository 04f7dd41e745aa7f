// markerfill tail against a test XPUB socket: one readable line per message.
#include <gtest/gtest.h>

#include <cstdio>
#include <random>
#include <string>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "markerfill/protocol/codec.hpp"
#include "stream_test_support.hpp"
#include "tail_command.hpp"

namespace markerfill::clients {
namespace {

std::vector<std::string> lines_of(std::FILE* file) {
  std::rewind(file);
  std::vector<std::string> lines;
  std::string line;
  for (int c = std::fgetc(file); c != EOF; c = std::fgetc(file)) {
    if (c == '\n') {
      lines.push_back(line);
      line.clear();
    } else {
      line += static_cast<char>(c);
    }
  }
  if (!line.empty()) lines.push_back(line);
  return lines;
}

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

TEST(StreamTail, PrintsEveryKindOfMessageOnOneLine) {
  zmq::context_t context(1);
  zmq::socket_t xpub(context, zmq::socket_type::xpub);
  xpub.set(zmq::sockopt::linger, 0);
  TailArgs args;
  args.endpoint = testing::bind_loopback(xpub);
  args.stream = "walk";
  args.frames = 3;
  args.timeout_ms = 10000;
  std::FILE* out = std::tmpfile();
  ASSERT_NE(out, nullptr);
  int code = -1;
  std::thread tail([&] { code = run_tail_command(args, out); });
  ASSERT_TRUE(testing::wait_for_subscription(xpub, "walk/"));

  protocol::MetadataMessage metadata;
  metadata.stream = "walk";
  metadata.metadata_version = 2;
  metadata.marker_names = {"A", "B", "C"};
  metadata.rate_hz = 100.0;
  metadata.model_state = protocol::ModelState::ready;
  metadata.model_version = 5;
  metadata.source = "line\nbreak";
  testing::publish(xpub, metadata);
  protocol::StatusMessage status;
  status.stream = "walk";
  status.time_ns = 123;
  status.message = "ok";
  status.details = {{"frames_in", 7}};
  testing::publish(xpub, status);
  testing::publish_raw(xpub, "walk/live", std::vector<std::byte>(5, std::byte{1}));
  for (std::uint64_t s = 0; s < 3; ++s) {
    protocol::FrameMessage frame;
    frame.stream = "walk";
    frame.sequence = 10 + s;
    frame.source_frame = 100 + static_cast<std::int64_t>(s);
    frame.metadata_version = 2;
    frame.positions_mm = {1, 2, 3, 4, 5, 6, std::nan(""), std::nan(""), std::nan("")};
    frame.states = {protocol::MarkerState::observed, protocol::MarkerState::filled_live,
                    protocol::MarkerState::unfillable};
    testing::publish(xpub, frame);
  }
  protocol::EndOfStreamMessage end;  // after the third frame: not printed
  end.stream = "walk";
  testing::publish(xpub, end);
  tail.join();
  EXPECT_EQ(code, 0);
  const std::vector<std::string> lines = lines_of(out);
  std::fclose(out);
  ASSERT_EQ(lines.size(), 6u);
  EXPECT_TRUE(contains(lines[0], "walk/meta v2")) << lines[0];
  EXPECT_TRUE(contains(lines[0], "markers=3")) << lines[0];
  EXPECT_TRUE(contains(lines[0], "model=ready/v5")) << lines[0];
  EXPECT_TRUE(contains(lines[1], "walk/status")) << lines[1];
  EXPECT_TRUE(contains(lines[1], "frames_in")) << lines[1];
  EXPECT_EQ(lines[2].rfind("! walk/live: ", 0), 0u) << lines[2];
  for (std::size_t s = 0; s < 3; ++s) {
    const std::string& line = lines[3 + s];
    EXPECT_EQ(line.rfind("walk/live seq=" + std::to_string(10 + s) +
                             " frame=" + std::to_string(100 + s) + " ",
                         0),
              0u)
        << line;
    EXPECT_TRUE(contains(line, "observed=1 filled_live=1 unfillable=1")) << line;
  }
}

TEST(StreamTail, TimeoutIsExitOne) {
  zmq::context_t context(1);
  zmq::socket_t xpub(context, zmq::socket_type::xpub);
  xpub.set(zmq::sockopt::linger, 0);
  TailArgs args;
  args.endpoint = testing::bind_loopback(xpub);
  args.timeout_ms = 150;
  std::FILE* out = std::tmpfile();
  ASSERT_NE(out, nullptr);
  int code = -1;
  const std::vector<std::string> lines =
      testing::stderr_lines_of([&] { code = run_tail_command(args, out); });
  std::fclose(out);
  EXPECT_EQ(code, 1);
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_NE(lines[0].find("no frame"), std::string::npos) << lines[0];
  EXPECT_NE(lines[1].find("0 frames, 0 lost"), std::string::npos) << lines[1];
}

}  // namespace
}  // namespace markerfill::clients
