// End to end: the UDP payloads of a recorded Motive 2.1 session played over loopback to
// `markerfill bridge natnet` (this test answers the bridge's requests with the recorded
// replies), a real markerfilld receiving, and the frames it publishes checked.
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <map>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "markerfill/bridges/natnet_decoder.hpp"
#include "natnet_test_support.hpp"
#include "pcapng_reader.hpp"
#include "test_support.hpp"

namespace markerfill::bridges::natnet {
namespace {

using namespace std::chrono_literals;
using SteadyClock = std::chrono::steady_clock;

struct Child {
  pid_t pid = -1;
  int err_fd = -1;
};

Child spawn(const std::vector<std::string>& args) {
  int err_pipe[2];
  if (pipe(err_pipe) != 0) return {};
  std::vector<std::string> storage = args;
  storage.insert(storage.begin(), MARKERFILL_PATH);
  std::vector<char*> argv;
  for (std::string& a : storage) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t pid = fork();
  if (pid == 0) {
    dup2(err_pipe[1], STDERR_FILENO);
    close(err_pipe[0]);
    close(err_pipe[1]);
    execv(argv[0], argv.data());
    _exit(127);
  }
  close(err_pipe[1]);
  fcntl(err_pipe[0], F_SETFL, O_NONBLOCK);
  return Child{pid, err_pipe[0]};
}

void drain(int fd, std::string& text) {
  char buffer[4096];
  ssize_t n = 0;
  while ((n = read(fd, buffer, sizeof buffer)) > 0)
    text.append(buffer, static_cast<std::size_t>(n));
}

int wait_exit(Child child, std::string& err, std::chrono::milliseconds timeout) {
  const auto deadline = SteadyClock::now() + timeout;
  int status = 0;
  while (SteadyClock::now() < deadline) {
    drain(child.err_fd, err);
    if (waitpid(child.pid, &status, WNOHANG) == child.pid) {
      drain(child.err_fd, err);
      close(child.err_fd);
      return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    }
    std::this_thread::sleep_for(10ms);
  }
  kill(child.pid, SIGKILL);
  waitpid(child.pid, &status, 0);
  drain(child.err_fd, err);
  close(child.err_fd);
  return -1;
}

// The recorded session: the server's reply to each kind of request, and the frames.
struct Session {
  std::map<std::string, std::vector<std::byte>> replies;  // by request key
  std::vector<std::vector<std::byte>> frames;
  std::vector<std::uint64_t> frame_times_us;  // capture time of each frame
};

std::string request_key(const std::vector<std::byte>& datagram) {
  Result<Packet> p = split_packet(datagram);
  if (!p) return "?";
  std::string key = std::to_string(p->message_id);
  if (p->message_id == static_cast<std::uint16_t>(MessageId::request)) {
    for (std::byte b : p->payload) {
      if (b == std::byte{0}) break;
      key += static_cast<char>(b);
    }
  }
  return key;
}

std::optional<Session> load_session() {
  std::string problem;
  const std::optional<std::vector<testing::UdpDatagram>> datagrams =
      testing::read_pcapng_udp(testing::shared_natnet("raw/traffic.pcapng"), problem);
  if (!datagrams) return std::nullopt;
  Session session;
  // Replies name their request by type; string requests are answered in order.
  std::vector<std::string> pending_strings;
  for (const testing::UdpDatagram& d : *datagrams) {
    if (d.destination_port == 1510) {
      const std::string key = request_key(d.payload);
      if (key.size() > 1 && key[0] == '2') pending_strings.push_back(key);
    } else if (d.source_port == 1510) {
      Result<Packet> p = split_packet(d.payload);
      if (!p) continue;
      switch (static_cast<MessageId>(p->message_id)) {
        case MessageId::server_info:
          session.replies.emplace("0", d.payload);
          break;
        case MessageId::model_definitions:
          session.replies.emplace("4", d.payload);
          break;
        case MessageId::response:
        case MessageId::unrecognized_request:
          if (!pending_strings.empty()) {
            session.replies.emplace(pending_strings.front(), d.payload);
            pending_strings.erase(pending_strings.begin());
          }
          break;
        default:
          break;
      }
    } else if (d.source_port == 1511) {
      session.frames.push_back(d.payload);
      session.frame_times_us.push_back(d.timestamp_us);
    }
  }
  return session;
}

// A NatNet server stand-in on 127.0.0.1: answers requests with the recorded replies.
class FakeServer {
 public:
  explicit FakeServer(Session session) : session_(std::move(session)) {
    fd_ = socket(AF_INET, SOCK_DGRAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = 0;
    bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a);
    socklen_t length = sizeof a;
    getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &length);
    port_ = ntohs(a.sin_port);
  }
  ~FakeServer() { close(fd_); }
  [[nodiscard]] int port() const { return port_; }
  [[nodiscard]] const std::optional<sockaddr_in>& data_peer() const { return data_peer_; }
  std::map<std::string, int> requests;
  // Replaces the reply to model-definition requests.
  void set_definitions(std::vector<std::byte> bytes) { session_.replies["4"] = std::move(bytes); }

  // Answers everything that arrives within `for_time`.
  void serve(std::chrono::milliseconds for_time) {
    const auto deadline = SteadyClock::now() + for_time;
    while (SteadyClock::now() < deadline) {
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, 5) <= 0) continue;
      std::vector<std::byte> buffer(65536);
      sockaddr_in from{};
      socklen_t length = sizeof from;
      const ssize_t n = recvfrom(fd_, buffer.data(), buffer.size(), 0,
                                 reinterpret_cast<sockaddr*>(&from), &length);
      if (n < 4) continue;
      buffer.resize(static_cast<std::size_t>(n));
      const std::string key = request_key(buffer);
      ++requests[key];
      if (key == "10") {
        data_peer_ = from;  // unicast keep-alive from the bridge's data socket
        continue;
      }
      const auto reply = session_.replies.find(key);
      if (reply != session_.replies.end()) send_to(reply->second, from);
    }
  }

  void send_to(const std::vector<std::byte>& bytes, const sockaddr_in& to) {
    sendto(fd_, bytes.data(), bytes.size(), 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
  }

  // A frame to the bridge's data socket, answering requests between frames.
  void send_frame(const std::vector<std::byte>& bytes) {
    send_to(bytes, *data_peer_);
    serve(1ms);
  }

 private:
  Session session_;
  int fd_ = -1;
  int port_ = 0;
  std::optional<sockaddr_in> data_peer_;
};

FrameOfData decode(const std::vector<std::byte>& datagram) {
  FrameOfData f;
  Result<Packet> p = split_packet(datagram);
  EXPECT_TRUE(p.ok());
  EXPECT_TRUE(decode_frame_into(p->payload, Version{3, 0, 0, 0}, f).ok());
  return f;
}

TEST(BridgeNatNet, RecordedMotiveSessionReachesTheDaemon) {
  if (!std::filesystem::exists(testing::shared_natnet("raw/traffic.pcapng"))) {
    GTEST_SKIP() << "../shared/data/natnet is absent";
  }
  std::optional<Session> session = load_session();
  ASSERT_TRUE(session);
  ASSERT_EQ(session->frames.size(), 518u);
  ASSERT_TRUE(session->replies.count("0") && session->replies.count("4") &&
              session->replies.count("2FrameRate"));
  std::vector<std::vector<std::byte>> frames = session->frames;
  const std::vector<std::uint64_t> times_us = session->frame_times_us;
  // Frame 50: marker 3 solved by Motive's model, not seen (ModelSolved | HasModel).
  constexpr std::size_t marker3_params = 4 + 122 + 2 * 26 + 20;
  const std::int16_t model_solved = 0x0c;
  std::memcpy(frames[50].data() + marker3_params, &model_solved, 2);
  ASSERT_TRUE(decode(frames[50]).labeled_markers[2].model_solved());
  ASSERT_FALSE(decode(frames[50]).labeled_markers[2].point_cloud_solved());
  FakeServer server(std::move(*session));

  server::test::DaemonThread daemon(server::test::loopback_config());
  ASSERT_TRUE(daemon.ok());
  zmq::context_t context(1);
  server::test::Subscriber subscriber(context, daemon.output(),
                                      std::vector<std::string>{"motive/"});
  ASSERT_TRUE(subscriber.wait_until_connected(5s));

  Child bridge = spawn({"bridge", "natnet", "--server", "127.0.0.1", "--local", "127.0.0.1",
                        "--command-port", std::to_string(server.port()), "--unicast", "--to",
                        daemon.input(), "--stream", "motive", "--status-period", "0"});
  ASSERT_GT(bridge.pid, 0);
  // Handshake: connect, FrameRate, model definitions, then the data socket's keep-alive.
  const auto deadline = SteadyClock::now() + 10s;
  while (!server.data_peer() && SteadyClock::now() < deadline) server.serve(20ms);
  ASSERT_TRUE(server.data_peer()) << "the bridge never opened its data socket";
  EXPECT_EQ(server.requests["0"], 1);
  EXPECT_EQ(server.requests["2FrameRate"], 1);
  EXPECT_EQ(server.requests["4"], 1);

  // The recorded frames at their recorded times, with three malformed packets among them.
  std::vector<std::byte> truncated = frames[10];
  truncated.resize(100);
  std::vector<std::byte> bad_count = frames[20];
  const std::int32_t huge = 1 << 30;
  std::memcpy(bad_count.data() + 8, &huge, 4);  // the marker-set count
  const SteadyClock::time_point start = SteadyClock::now();
  for (std::size_t i = 0; i < frames.size(); ++i) {
    std::this_thread::sleep_until(start + std::chrono::microseconds(times_us[i] - times_us[0]));
    server.send_frame(frames[i]);
    if (i == 100) server.send_frame(truncated);
    if (i == 200) server.send_frame(bad_count);
    if (i == 300) server.send_frame(std::vector<std::byte>(3, std::byte{7}));
  }
  server.serve(300ms);
  kill(bridge.pid, SIGINT);
  std::string err;
  EXPECT_EQ(wait_exit(bridge, err, 10s), 0) << err;

  const server::test::Collected got =
      server::test::collect_until_eos(subscriber, "motive", 3s, std::chrono::seconds(20));
  ASSERT_TRUE(got.eos.has_value()) << err;
  EXPECT_FALSE(got.frame_before_metadata);
  ASSERT_FALSE(got.metadata.empty());
  EXPECT_EQ(got.metadata.front().marker_names,
            (std::vector<std::string>{"RaceQuad:Marker1", "RaceQuad:Marker2", "RaceQuad:Marker3",
                                      "RaceQuad:Marker4", "RaceQuad:Marker5"}));
  EXPECT_DOUBLE_EQ(got.metadata.front().rate_hz, 120.0);
  ASSERT_EQ(got.live.size(), frames.size()) << err;
  const FrameOfData first = decode(frames.front());
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const FrameOfData f = decode(frames[i]);
    const protocol::FrameMessage& out = got.live[i];
    EXPECT_EQ(out.source_frame, f.frame_number);
    EXPECT_EQ(out.sequence, i);
    ASSERT_EQ(out.states.size(), 5u);
    for (std::size_t k = 0; k < 5; ++k) {
      const LabeledMarker& m = f.labeled_markers[k];
      ASSERT_EQ(m.marker_id(), k + 1);
      const protocol::MarkerState expected_state = i == 50 && k == 2
                                                       ? protocol::MarkerState::source_filled
                                                       : protocol::MarkerState::observed;
      EXPECT_EQ(out.states[k], expected_state) << i << " " << k;
      EXPECT_NEAR(out.positions_mm[3 * k + 0], 1000.0 * m.position.x, 1e-9);
      EXPECT_NEAR(out.positions_mm[3 * k + 1], 1000.0 * m.position.y, 1e-9);
      EXPECT_NEAR(out.positions_mm[3 * k + 2], 1000.0 * m.position.z, 1e-9);
    }
    // Capture times follow the server's mid-exposure clock (3 312 787 ticks per second), up to
    // the re-anchoring on the fastest transit (loopback scheduling jitter).
    const double expected_ns =
        static_cast<double>(f.mid_exposure_ticks - first.mid_exposure_ticks) * 1e9 / 3312787.0;
    EXPECT_NEAR(static_cast<double>(out.capture_time_ns - got.live.front().capture_time_ns),
                expected_ns, 2e6);
  }
  EXPECT_NE(err.find("518 frames in, 518 sent, 3 malformed"), std::string::npos) << err;
  EXPECT_NE(err.find("0 occluded, 1 source-filled"), std::string::npos) << err;
  EXPECT_NE(err.find("dropped a malformed data packet (100 bytes): size_mismatch"),
            std::string::npos)
      << err;
  EXPECT_NE(err.find("bad_count"), std::string::npos) << err;
  EXPECT_NE(err.find("dropped a malformed data packet (3 bytes): truncated"), std::string::npos)
      << err;
}

// Motive flags "tracked models changed": the bridge fetches the definitions again and the
// daemon gets the new marker names as new Metadata; a restarted take starts a new session.
TEST(BridgeNatNet, ModelChangeAndRestartBringNewMetadata) {
  if (!std::filesystem::exists(testing::shared_natnet("raw/traffic.pcapng"))) {
    GTEST_SKIP() << "../shared/data/natnet is absent";
  }
  std::optional<Session> session = load_session();
  ASSERT_TRUE(session);
  const std::vector<std::vector<std::byte>> frames = session->frames;
  std::vector<std::byte> renamed = session->replies["4"];
  FakeServer server(std::move(*session));

  server::test::DaemonThread daemon(server::test::loopback_config());
  ASSERT_TRUE(daemon.ok());
  zmq::context_t context(1);
  server::test::Subscriber subscriber(context, daemon.output(),
                                      std::vector<std::string>{"motive/"});
  ASSERT_TRUE(subscriber.wait_until_connected(5s));
  Child bridge = spawn({"bridge", "natnet", "--server", "127.0.0.1", "--local", "127.0.0.1",
                        "--command-port", std::to_string(server.port()), "--unicast", "--to",
                        daemon.input(), "--stream", "motive", "--status-period", "0"});
  const auto deadline = SteadyClock::now() + 10s;
  while (!server.data_peer() && SteadyClock::now() < deadline) server.serve(20ms);
  ASSERT_TRUE(server.data_peer());

  for (std::size_t i = 0; i < 100; ++i) server.send_frame(frames[i]);
  // The model's marker set renamed ("Marker1" → "Tip0001", same length), then flagged.
  const std::string from = "Marker1";
  const std::string to = "Tip0001";
  for (std::size_t i = 0; i + from.size() <= renamed.size(); ++i) {
    if (std::memcmp(renamed.data() + i, from.data(), from.size()) == 0) {
      std::memcpy(renamed.data() + i, to.data(), to.size());
    }
  }
  server.set_definitions(renamed);
  std::vector<std::byte> flagged = frames[100];
  const std::int16_t models_changed = 0x02;
  std::memcpy(flagged.data() + flagged.size() - 6, &models_changed, 2);  // params, then eod
  ASSERT_TRUE(decode(flagged).tracked_models_changed());
  server.send_frame(flagged);
  server.serve(200ms);
  for (std::size_t i = 101; i < 200; ++i) server.send_frame(frames[i]);
  // The take played again from the start: frame numbers go back.
  for (std::size_t i = 0; i < 50; ++i) server.send_frame(frames[i]);
  server.serve(300ms);
  kill(bridge.pid, SIGINT);
  std::string err;
  EXPECT_EQ(wait_exit(bridge, err, 10s), 0) << err;
  EXPECT_EQ(server.requests["4"], 2) << err;

  // The first run ends at the restart, the second at the bridge's exit.
  const server::test::Collected got =
      server::test::collect_until_eos(subscriber, "motive", 3s, std::chrono::seconds(20));
  ASSERT_TRUE(got.eos.has_value()) << err;
  EXPECT_EQ(got.eos->frame_count, 200u);
  ASSERT_EQ(got.live.size(), 200u) << err;
  const server::test::Collected again =
      server::test::collect_until_eos(subscriber, "motive", 3s, std::chrono::seconds(20));
  ASSERT_TRUE(again.eos.has_value()) << err;
  ASSERT_EQ(again.live.size(), 50u) << err;
  EXPECT_FALSE(again.frame_before_metadata);
  bool renamed_seen = false;
  for (const protocol::MetadataMessage& m : got.metadata) {
    if (!m.marker_names.empty() && m.marker_names[0] == "RaceQuad:Tip0001") renamed_seen = true;
  }
  EXPECT_TRUE(renamed_seen) << err;
  // Frames before and after the change follow two descriptions; the new run starts with the take.
  EXPECT_LT(got.live[50].metadata_version, got.live[150].metadata_version);
  EXPECT_EQ(again.live[0].source_frame, decode(frames[0]).frame_number);
  EXPECT_EQ(again.live[20].source_frame, decode(frames[20]).frame_number);
  for (const protocol::FrameMessage& f : again.live) {
    EXPECT_LT(f.source_frame, decode(frames[100]).frame_number);  // nothing of the old run
  }
  EXPECT_NE(err.find("tracked models changed: 5 markers (metadata version 2)"), std::string::npos)
      << err;
  EXPECT_NE(err.find("frame numbers restarted"), std::string::npos) << err;
  EXPECT_NE(err.find("1 restarts"), std::string::npos) << err;
}

TEST(BridgeNatNet, NoServerIsExitOneAndBadArgumentsExitTwo) {
  std::string err;
  Child c =
      spawn({"bridge", "natnet", "--server", "127.0.0.1", "--command-port", "9", "--local",
             "127.0.0.1", "--to", "tcp://127.0.0.1:9", "--stream", "s", "--timeout-ms", "300"});
  EXPECT_EQ(wait_exit(c, err, 10s), 1);
  EXPECT_NE(err.find("no NatNet server answered at 127.0.0.1:9 within 300 ms"), std::string::npos)
      << err;
  err.clear();
  c = spawn({"bridge", "natnet", "--server", "motive.local", "--to", "tcp://127.0.0.1:9",
             "--stream", "s"});
  EXPECT_EQ(wait_exit(c, err, 10s), 2);
  EXPECT_NE(err.find("is not an IPv4 address"), std::string::npos) << err;
}

// A server that announces NatNet 5.0: a clear error, no frames decoded as garbage.
TEST(BridgeNatNet, NewerServerVersionIsRefusedClearly) {
  std::vector<std::byte> info =
      testing::read_bytes(testing::bundled_natnet("serverinfo_packet_v3.bin"));
  info[4 + 256 + 4] = std::byte{5};  // NatNet version major
  Session session;
  session.replies["0"] = info;
  FakeServer server(std::move(session));
  server::test::DaemonThread daemon(server::test::loopback_config());
  ASSERT_TRUE(daemon.ok());
  Child c = spawn({"bridge", "natnet", "--server", "127.0.0.1", "--local", "127.0.0.1",
                   "--command-port", std::to_string(server.port()), "--to", daemon.input(),
                   "--stream", "s", "--timeout-ms", "2000"});
  server.serve(1500ms);
  std::string err;
  EXPECT_EQ(wait_exit(c, err, 10s), 1);
  EXPECT_NE(err.find("speaks NatNet 5.0.0.0; this bridge decodes NatNet 2.x to 4.x only"),
            std::string::npos)
      << err;
}

}  // namespace
}  // namespace markerfill::bridges::natnet
