#include "test_support.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>

#include "markerfill/formats/trial.hpp"
#include "markerfill/formats/trial_io.hpp"

namespace markerfill::server::test {

std::optional<Recording> load_recording(const std::string& file, std::ptrdiff_t max_frames) {
  const std::string path = std::string(MARKERFILL_TEST_DATA_DIR) + "/" + file;
  formats::Result<formats::Trial> read = formats::read_trial(path);
  if (!read) {
    ADD_FAILURE() << "cannot read " << path << ": " << read.error().message;
    return std::nullopt;
  }
  const formats::Trial& trial = read.value();
  const std::optional<double> scale = formats::millimetres_per_unit(trial.units);
  if (!scale) {
    ADD_FAILURE() << path << ": unknown unit '" << trial.units << "'";
    return std::nullopt;
  }
  Recording recording;
  recording.names = trial.labels;
  recording.rate_hz = trial.rate_hz;
  recording.first_frame = trial.first_frame;
  const std::ptrdiff_t rows =
      max_frames < 0 ? trial.frame_count() : std::min(max_frames, trial.frame_count());
  recording.frames_mm = trial.positions.topRows(rows) * *scale;
  return recording;
}

Config loopback_config() {
  Config config;
  config.input_endpoint = "tcp://127.0.0.1:*";
  config.output_endpoint = "tcp://127.0.0.1:*";
  config.handle_signals = false;
  config.log_level = "warn";
  return config;
}

DaemonThread::DaemonThread(Config config) : daemon_(std::move(config)) {
  if (const auto error = daemon_.bind(); !error) {
    ADD_FAILURE() << "bind: " << error.error().message;
    return;
  }
  ok_ = true;
  thread_ = std::thread([this] { daemon_.run(); });
}

void DaemonThread::stop() {
  if (thread_.joinable()) {
    daemon_.request_stop();
    thread_.join();
  }
}

DaemonThread::~DaemonThread() {
  stop();
}

Subscriber::Subscriber(zmq::context_t& context, const std::string& endpoint,
                       const std::vector<std::string>& prefixes)
    : socket_(context, zmq::socket_type::sub) {
  socket_.set(zmq::sockopt::linger, 0);
  socket_.set(zmq::sockopt::rcvhwm, 0);
  for (const std::string& prefix : prefixes) socket_.set(zmq::sockopt::subscribe, prefix);
  socket_.set(zmq::sockopt::subscribe, std::string(protocol::daemon_status_topic));
  socket_.connect(endpoint);
}

std::optional<Received> Subscriber::receive(std::chrono::milliseconds timeout) {
  zmq_pollitem_t items[] = {{socket_.handle(), 0, ZMQ_POLLIN, 0}};
  if (zmq::poll(items, 1, timeout) <= 0) return std::nullopt;
  std::vector<zmq::message_t> parts;
  zmq::message_t part;
  do {
    if (!socket_.recv(part, zmq::recv_flags::none)) return std::nullopt;
    parts.push_back(std::move(part));
  } while (socket_.get(zmq::sockopt::rcvmore));
  if (parts.size() != 2) {
    ADD_FAILURE() << "published message with " << parts.size() << " parts";
    return std::nullopt;
  }
  const std::span<const std::byte> payload(static_cast<const std::byte*>(parts[1].data()),
                                           parts[1].size());
  protocol::DecodeResult<protocol::Message> decoded = protocol::decode(payload);
  if (!decoded) {
    ADD_FAILURE() << "undecodable published message: " << protocol::to_string(decoded.error());
    return std::nullopt;
  }
  Received received{parts[0].to_string(), std::move(decoded).value()};
  const protocol::DecodeResult<protocol::MessageHeader> header = protocol::peek_header(payload);
  EXPECT_TRUE(header && protocol::topic_matches(received.topic, *header)) << received.topic;
  return received;
}

bool Subscriber::wait_until_connected(std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    std::optional<Received> received = receive(std::max(left, std::chrono::milliseconds(1)));
    if (received && received->topic == protocol::daemon_status_topic) return true;
  }
  return false;
}

Producer::Producer(zmq::context_t& context, const std::string& endpoint)
    : socket_(context, zmq::socket_type::push) {
  socket_.set(zmq::sockopt::linger, 2000);
  socket_.set(zmq::sockopt::sndtimeo, 5000);  // never block a test forever
  socket_.connect(endpoint);
}

void Producer::send_bytes(const std::vector<std::byte>& bytes) {
  const zmq::send_result_t sent =
      socket_.send(zmq::const_buffer(bytes.data(), bytes.size()), zmq::send_flags::none);
  ASSERT_TRUE(sent.has_value()) << "producer send timed out";
}

void Producer::send(const protocol::Message& message) {
  std::vector<std::byte> bytes;
  ASSERT_TRUE(protocol::encode(message, bytes).ok());
  send_bytes(bytes);
}

void Producer::send_metadata(const std::string& stream, const Recording& recording,
                             std::uint32_t version) {
  protocol::MetadataMessage metadata;
  metadata.stream = stream;
  metadata.metadata_version = version;
  metadata.marker_names = recording.names;
  metadata.rate_hz = recording.rate_hz;
  metadata.source = "test";
  send(metadata);
}

protocol::FrameMessage input_frame(const std::string& stream, const Recording& recording,
                                   std::ptrdiff_t t, std::uint64_t sequence,
                                   std::uint32_t metadata_version) {
  protocol::FrameMessage frame;
  frame.stream = stream;
  frame.sequence = sequence;
  frame.source_frame = recording.first_frame + t;
  frame.capture_time_ns =
      1'000'000'000 +
      static_cast<std::int64_t>(std::llround(static_cast<double>(t) * 1e9 / recording.rate_hz));
  frame.metadata_version = metadata_version;
  const std::ptrdiff_t D = recording.frames_mm.cols();
  frame.positions_mm.resize(static_cast<std::size_t>(D));
  for (std::ptrdiff_t i = 0; i < D; ++i) {
    frame.positions_mm[static_cast<std::size_t>(i)] = recording.frames_mm(t, i);
  }
  frame.states.assign(static_cast<std::size_t>(D / 3), protocol::MarkerState::unset);
  return frame;
}

void Producer::send_frame(const std::string& stream, const Recording& recording, std::ptrdiff_t t,
                          std::uint64_t sequence, std::uint32_t metadata_version) {
  send(input_frame(stream, recording, t, sequence, metadata_version));
}

void Producer::send_end(const std::string& stream, std::uint64_t frame_count,
                        std::int64_t last_source) {
  protocol::EndOfStreamMessage eos;
  eos.stream = stream;
  eos.frame_count = frame_count;
  eos.last_source_frame = last_source;
  send(eos);
}

ReferenceRun run_reference(const engine::FrameMatrix& frames_mm,
                           const engine::StreamingOptions& options) {
  engine::StreamingFiller filler(frames_mm.cols(), options);
  ReferenceRun run;
  for (std::ptrdiff_t t = 0; t < frames_mm.rows(); ++t) {
    const engine::Vector row = frames_mm.row(t).transpose();
    run.live.push_back(filler.push(row, run.smoothed));
  }
  filler.flush(run.smoothed);
  return run;
}

engine::StreamingOptions as_served(engine::StreamingOptions options, const Collected& got,
                                   std::int64_t* late_swaps) {
  // Each status carries the newest spans; their union over the statuses is the schedule.
  std::map<std::uint32_t, engine::ModelSpan> spans;
  std::int64_t late = 0;
  for (const protocol::StatusMessage& status : got.status) {
    const nlohmann::json& details = status.details;
    if (!details.contains("late_swaps") || details["late_swaps"].is_null()) continue;
    late = details["late_swaps"].get<std::int64_t>();
    for (const nlohmann::json& span : details["model"]["schedule"]) {
      const auto version = span["version"].get<std::uint32_t>();
      spans[version] = engine::ModelSpan{version, span["first_frame"].get<std::int64_t>(),
                                         span["snapshot_frame"].get<std::int64_t>()};
    }
  }
  if (late_swaps != nullptr) *late_swaps = late;
  if (late == 0) return options;
  options.forced_schedule.clear();
  for (const auto& [version, span] : spans) options.forced_schedule.push_back(span);
  return options;
}

Collected collect_until_eos(Subscriber& subscriber, const std::string& stream,
                            std::chrono::milliseconds per_message, std::chrono::seconds total) {
  Collected out;
  const auto deadline = std::chrono::steady_clock::now() + total;
  std::vector<std::uint32_t> versions_seen;
  bool done = false;
  while (std::chrono::steady_clock::now() < deadline) {
    std::optional<Received> received = subscriber.receive(per_message);
    if (!received) break;
    std::visit(
        [&](auto& message) {
          using T = std::decay_t<decltype(message)>;
          if constexpr (std::is_same_v<T, protocol::FrameMessage>) {
            if (message.stream != stream) return;
            if (std::find(versions_seen.begin(), versions_seen.end(), message.metadata_version) ==
                versions_seen.end()) {
              out.frame_before_metadata = true;
            }
            (message.smoothed ? out.smoothed : out.live).push_back(std::move(message));
          } else if constexpr (std::is_same_v<T, protocol::MetadataMessage>) {
            if (message.stream != stream) return;
            versions_seen.push_back(message.metadata_version);
            out.metadata.push_back(std::move(message));
          } else if constexpr (std::is_same_v<T, protocol::StatusMessage>) {
            if (message.stream != stream) return;
            out.status.push_back(std::move(message));
            done = out.eos.has_value();
          } else if constexpr (std::is_same_v<T, protocol::EndOfStreamMessage>) {
            if (message.stream == stream) out.eos = message;
          }
        },
        received->message);
    // The daemon publishes the stream's status right after its end of stream.
    if (done) break;
  }
  return out;
}

protocol::MarkerState expected_state(engine::SampleState state, bool smoothed) {
  switch (state) {
    case engine::SampleState::observed:
      return protocol::MarkerState::observed;
    case engine::SampleState::filled:
    case engine::SampleState::coasted:
      return smoothed ? protocol::MarkerState::filled_smoothed : protocol::MarkerState::filled_live;
    case engine::SampleState::unfillable:
      return protocol::MarkerState::unfillable;
    case engine::SampleState::missing:
      return protocol::MarkerState::missing;
  }
  return protocol::MarkerState::missing;
}

void expect_frames_match(const std::vector<protocol::FrameMessage>& published,
                         const std::vector<engine::StreamFrame>& reference, bool smoothed,
                         double tol_mm, const std::vector<std::vector<std::uint32_t>>& rejected) {
  ASSERT_EQ(published.size(), reference.size()) << (smoothed ? "smoothed" : "live");
  int reported = 0;
  for (std::size_t t = 0; t < published.size(); ++t) {
    const protocol::FrameMessage& got = published[t];
    const engine::StreamFrame& want = reference[t];
    ASSERT_EQ(want.index, static_cast<std::int64_t>(t));
    ASSERT_EQ(got.sequence, t) << "frames out of order or missing";
    ASSERT_EQ(got.smoothed, smoothed);
    ASSERT_EQ(got.marker_count(), want.states.size());
    ASSERT_TRUE(got.has_sd());
    for (std::size_t k = 0; k < got.marker_count(); ++k) {
      protocol::MarkerState state = expected_state(want.states[k], smoothed);
      if (t < rejected.size() &&
          std::find(rejected[t].begin(), rejected[t].end(), k) != rejected[t].end()) {
        state = protocol::MarkerState::input_rejected;
      }
      bool ok = got.states[k] == state;
      for (std::size_t c = 0; c < 3; ++c) {
        const double g = got.positions_mm[3 * k + c];
        const double w = want.positions(static_cast<Eigen::Index>(3 * k + c));
        ok = ok && (std::isnan(w) ? std::isnan(g) : std::abs(g - w) <= tol_mm);
      }
      const double wsd = want.sd(static_cast<Eigen::Index>(k));
      const double gsd = got.sd_mm[k];
      ok = ok && (std::isnan(wsd) ? std::isnan(gsd) : std::abs(gsd - wsd) <= 1e-5 * (1 + wsd));
      if (!ok && reported++ < 5) {
        ADD_FAILURE() << (smoothed ? "smoothed" : "live") << " frame " << t << " marker " << k
                      << ": state " << static_cast<int>(got.states[k]) << " vs "
                      << static_cast<int>(state) << ", x " << got.positions_mm[3 * k] << " vs "
                      << want.positions(static_cast<Eigen::Index>(3 * k)) << ", sd " << gsd
                      << " vs " << wsd;
      }
    }
  }
  EXPECT_EQ(reported, 0);
}

}  // namespace markerfill::server::test
