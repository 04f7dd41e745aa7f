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

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <map>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "child_process.hpp"
#include "markerfill/bridges/natnet_decoder.hpp"
#include "natnet_test_support.hpp"
#include "pcapng_reader.hpp"
#include "test_support.hpp"

namespace markerfill::bridges::natnet {
namespace {

using namespace std::chrono_literals;
using SteadyClock = std::chrono::steady_clock;

// markerfill with its stderr on a pipe.
test::ChildProcess spawn(const std::vector<std::string>& args) {
  std::vector<std::string> argv = args;
  argv.insert(argv.begin(), MARKERFILL_PATH);
  test::SpawnOptions options;
  options.err = test::ChildOutput::pipe;
  return test::ChildProcess(argv, options);
}

// Exit code (-1: killed at the timeout), its stderr appended to `err` as it runs.
int wait_exit(test::ChildProcess& child, std::string& err, std::chrono::milliseconds timeout) {
  const auto deadline = SteadyClock::now() + timeout;
  std::optional<int> code;
  while (!code && SteadyClock::now() < deadline) {
    test::read_available(child.err_fd(), err);
    code = child.wait(10ms);
  }
  const int result = code ? *code : child.wait_or_kill(0ms);
  test::read_available(child.err_fd(), err);
  return result;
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

  test::ChildProcess bridge =
      spawn({"bridge", "natnet", "--server", "127.0.0.1", "--local", "127.0.0.1", "--command-port",
             std::to_string(server.port()), "--unicast", "--to", daemon.input(), "--stream",
             "motive", "--status-period", "0"});
  ASSERT_TRUE(bridge.running());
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
  bridge.signal(SIGINT);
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
  test::ChildProcess bridge =
      spawn({"bridge", "natnet", "--server", "127.0.0.1", "--local", "127.0.0.1", "--command-port",
             std::to_string(server.port()), "--unicast", "--to", daemon.input(), "--stream",
             "motive", "--status-period", "0"});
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
  bridge.signal(SIGINT);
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
  test::ChildProcess c =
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
  test::ChildProcess c = spawn({"bridge", "natnet", "--server", "127.0.0.1", "--local", "127.0.0.1",
                                "--command-port", std::to_string(server.port()), "--to",
                                daemon.input(), "--stream", "s", "--timeout-ms", "2000"});
  server.serve(1500ms);
  std::string err;
  EXPECT_EQ(wait_exit(c, err, 10s), 1);
  EXPECT_NE(err.find("speaks NatNet 5.0.0.0; this bridge decodes NatNet 2.x to 4.x only"),
            std::string::npos)
      << err;
}

}  // namespace
}  // namespace markerfill::bridges::natnet

namespace markerfill::bridges::natnet {
namespace {

void put_bytes(std::vector<std::byte>& out, const void* data, std::size_t n) {
  const auto* p = static_cast<const std::byte*>(data);
  out.insert(out.end(), p, p + n);
}
template <class T>
void put(std::vector<std::byte>& out, T value) {
  put_bytes(out, &value, sizeof value);
}
void put_string(std::vector<std::byte>& out, const std::string& s) {
  put_bytes(out, s.c_str(), s.size() + 1);
}
std::vector<std::byte> with_header(std::uint16_t id, const std::vector<std::byte>& payload) {
  std::vector<std::byte> out;
  put<std::uint16_t>(out, id);
  put<std::uint16_t>(out, static_cast<std::uint16_t>(payload.size()));
  out.insert(out.end(), payload.begin(), payload.end());
  return out;
}

// NatNet 3.0 model definitions: one rigid body "Body" (id 1) and its marker set M1..Mn.
std::vector<std::byte> synthetic_definitions(int markers) {
  std::vector<std::byte> p;
  put<std::int32_t>(p, 2);
  put<std::int32_t>(p, 1);
  put_string(p, "Body");
  put<std::int32_t>(p, 1);
  put<std::int32_t>(p, -1);
  for (int a = 0; a < 3; ++a) put<float>(p, 0.0F);
  put<std::int32_t>(p, markers);
  for (int k = 0; k < 3 * markers; ++k) put<float>(p, 0.01F * static_cast<float>(k));
  for (int k = 0; k < markers; ++k) put<std::int32_t>(p, 0);
  put<std::int32_t>(p, 0);
  put_string(p, "Body");
  put<std::int32_t>(p, markers);
  for (int k = 0; k < markers; ++k) {
    std::string name(1, 'M');  // not "M" + ...: GCC 12 -Wrestrict false positive
    name += std::to_string(k + 1);
    put_string(p, name);
  }
  return with_header(5, p);
}

// A NatNet 3.0 frame of `markers` labelled markers of model 1.
std::vector<std::byte> synthetic_frame(std::int32_t number, int markers, std::uint64_t ticks) {
  std::vector<std::byte> p;
  put<std::int32_t>(p, number);
  for (int section = 0; section < 4; ++section) put<std::int32_t>(p, 0);  // sets .. skeletons
  put<std::int32_t>(p, markers);
  for (int k = 0; k < markers; ++k) {
    put<std::uint32_t>(p, (1u << 16) | static_cast<std::uint32_t>(k + 1));
    const float phase = 0.01F * static_cast<float>(number) + static_cast<float>(k);
    put<float>(p, std::cos(phase));
    put<float>(p, std::sin(phase));
    put<float>(p, 1.0F + 0.001F * static_cast<float>(k));
    put<float>(p, 0.014F);
    put<std::int16_t>(p, 0x0a);
    put<float>(p, 0.0002F);
  }
  put<std::int32_t>(p, 0);  // force plates
  put<std::int32_t>(p, 0);  // devices
  put<std::uint32_t>(p, 0);
  put<std::uint32_t>(p, 0);
  put<double>(p, static_cast<double>(ticks) / 3312787.0);
  put<std::uint64_t>(p, ticks);
  put<std::uint64_t>(p, ticks + 10000);
  put<std::uint64_t>(p, ticks + 12000);
  put<std::int16_t>(p, 0);
  put<std::int32_t>(p, 0);
  return with_header(7, p);
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

std::int64_t wall_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// Added latency of the NatNet hop (UDP datagram sent → daemon receipt) beside the daemon's own
// (receipt → publication of the live frame), at 240 Hz x 100 markers for 10 s once the daemon
// publishes the stream. Not in CI:
// build/tests/bridges/bridges_natnet_e2e_test --gtest_also_run_disabled_tests
//   --gtest_filter='*HopLatency*'
TEST(BridgeNatNet, DISABLED_HopLatencyAt240HzWith100Markers) {
  constexpr int markers = 100;
  constexpr double rate_hz = 240.0;
  constexpr int frames = 2400;
  Session session;
  session.replies["0"] = testing::read_bytes(testing::bundled_natnet("serverinfo_packet_v3.bin"));
  std::vector<std::byte> rate;
  put<float>(rate, static_cast<float>(rate_hz));
  session.replies["2FrameRate"] = with_header(3, rate);
  session.replies["4"] = synthetic_definitions(markers);
  FakeServer server(std::move(session));
  server::test::DaemonThread daemon(server::test::loopback_config());
  ASSERT_TRUE(daemon.ok());
  zmq::context_t context(1);
  server::test::Subscriber subscriber(context, daemon.output(),
                                      std::vector<std::string>{"bench/live"});
  ASSERT_TRUE(subscriber.wait_until_connected(5s));
  test::ChildProcess bridge =
      spawn({"bridge", "natnet", "--server", "127.0.0.1", "--local", "127.0.0.1", "--command-port",
             std::to_string(server.port()), "--unicast", "--to", daemon.input(), "--stream",
             "bench", "--status-period", "0"});
  const auto deadline = SteadyClock::now() + 10s;
  while (!server.data_peer() && SteadyClock::now() < deadline) server.serve(20ms);
  ASSERT_TRUE(server.data_peer());

  // Frames 0 .. warm_up - 1 are sent until the daemon publishes the stream (it holds its input
  // for a moment after it starts listening, then builds the stream's filler): start-up, not the
  // hop. The timed frames follow them; only their times are recorded.
  constexpr int max_warm_up = 2 * static_cast<int>(rate_hz);
  // Written here, read by the receiver: the datagram between them is invisible to TSan.
  std::vector<std::atomic<std::int64_t>> sent_ns(max_warm_up + frames);
  std::vector<double> hop_ms;
  std::vector<double> daemon_ms;
  std::vector<std::int64_t> received_ns(sent_ns.size(), 0);
  std::atomic<bool> published{false};
  std::atomic<bool> sending_done{false};
  std::thread receiver([&] {
    // Daemon status keeps arriving, so the end is a deadline after the last frame was sent.
    std::optional<SteadyClock::time_point> stop_at;
    while (!stop_at || SteadyClock::now() < *stop_at) {
      if (!stop_at && sending_done) stop_at = SteadyClock::now() + 2s;
      std::optional<server::test::Received> r = subscriber.receive(100ms);
      if (!r) continue;
      if (const auto* f = std::get_if<protocol::FrameMessage>(&r->message)) {
        published = true;
        const auto i = static_cast<std::size_t>(f->source_frame);
        if (i < sent_ns.size() && sent_ns[i].load() != 0) {
          hop_ms.push_back(static_cast<double>(f->receive_time_ns - sent_ns[i].load()) / 1e6);
          received_ns[i] = f->receive_time_ns;
          daemon_ms.push_back(static_cast<double>(f->publish_time_ns - f->receive_time_ns) / 1e6);
        }
      }
    }
  });
  std::vector<std::vector<std::byte>> packets;
  for (int i = 0; i < max_warm_up + frames; ++i) {
    packets.push_back(
        synthetic_frame(i, markers, 1'000'000 + static_cast<std::uint64_t>(i) * 13803));
  }
  const auto period = std::chrono::microseconds(static_cast<std::int64_t>(1e6 / rate_hz));
  const SteadyClock::time_point warm_up_start = SteadyClock::now();
  int warm_up = 0;
  while (warm_up < max_warm_up && !published) {
    std::this_thread::sleep_until(warm_up_start + warm_up * period);
    server.send_to(packets[static_cast<std::size_t>(warm_up)], *server.data_peer());
    ++warm_up;
  }
  if (!published) {
    sending_done = true;
    receiver.join();
    bridge.signal(SIGINT);
    std::string err;
    (void)wait_exit(bridge, err, 10s);
    FAIL() << "the daemon published nothing in " << max_warm_up << " frames\n" << err;
  }
  const SteadyClock::time_point start = SteadyClock::now() + period;
  for (int t = 0; t < frames; ++t) {
    const auto i = static_cast<std::size_t>(warm_up + t);
    std::this_thread::sleep_until(
        start + std::chrono::microseconds(static_cast<std::int64_t>(t * 1e6 / rate_hz)));
    sent_ns[i] = wall_ns();
    server.send_to(packets[i], *server.data_peer());
  }
  sending_done = true;
  receiver.join();
  bridge.signal(SIGINT);
  std::string err;
  EXPECT_EQ(wait_exit(bridge, err, 10s), 0) << err;
  std::printf("natnet hop (UDP sent -> daemon receipt): p50 %.3f ms, p99 %.3f ms (%zu frames)\n",
              percentile(hop_ms, 0.5), percentile(hop_ms, 0.99), hop_ms.size());
  std::printf("daemon (receipt -> live publication):    p50 %.3f ms, p99 %.3f ms\n",
              percentile(daemon_ms, 0.5), percentile(daemon_ms, 0.99));
  // Late frames: how many reached the daemon together with the frame after them.
  int late = 0;
  int with_next = 0;
  for (std::size_t i = 0; i + 1 < received_ns.size(); ++i) {
    if (received_ns[i] == 0 || received_ns[i] - sent_ns[i].load() < 2'000'000) continue;
    ++late;
    if (received_ns[i + 1] != 0 && received_ns[i + 1] - received_ns[i] < 500'000) ++with_next;
  }
  std::printf("frames later than 2 ms: %d, of which %d arrived with the next frame\n", late,
              with_next);
  std::printf("%s", err.c_str());
  EXPECT_GT(hop_ms.size(), static_cast<std::size_t>(frames) * 9 / 10);
}

}  // namespace
}  // namespace markerfill::bridges::natnet
