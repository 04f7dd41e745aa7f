// End-to-end: producers PUSH over TCP loopback to an in-process Daemon, a SUB socket collects
// what it publishes, and the frames are compared with StreamingFiller run directly.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <thread>

#include "test_support.hpp"

namespace markerfill::server::test {
namespace {

using namespace std::chrono_literals;

constexpr double tol_mm = 1e-3;
const std::string tennis = "ktk_derrick_tennis-serve-nan.c3d";

// Sends the whole recording and collects the stream until its end of stream.
// `speed` > 0: frames are paced at that multiple of the recording's rate (as a capture system
// sends them), so fits can finish before their swap frames; 0: as fast as the sockets take them.
Collected stream_through_daemon(const Config& config, const Recording& recording,
                                const std::string& stream, double speed = 0.0) {
  DaemonThread daemon(config);
  if (!daemon.ok()) return {};
  zmq::context_t context;
  Subscriber subscriber(context, daemon.output(), {protocol::stream_subscription_prefix(stream)});
  EXPECT_TRUE(subscriber.wait_until_connected(5s));
  Producer producer(context, daemon.input());
  producer.send_metadata(stream, recording);
  const auto start = std::chrono::steady_clock::now();
  for (std::ptrdiff_t t = 0; t < recording.frames_mm.rows(); ++t) {
    if (speed > 0.0) {
      std::this_thread::sleep_until(
          start + std::chrono::nanoseconds(
                      std::llround(static_cast<double>(t) * 1e9 / (speed * recording.rate_hz))));
    }
    producer.send_frame(stream, recording, t, static_cast<std::uint64_t>(t));
  }
  producer.send_end(stream, static_cast<std::uint64_t>(recording.frames_mm.rows()),
                    recording.first_frame + recording.frames_mm.rows() - 1);
  return collect_until_eos(subscriber, stream, 5s, 60s);
}

void expect_model_versions(const Collected& got, const std::vector<protocol::FrameMessage>& frames,
                           const std::vector<engine::StreamFrame>& reference) {
  std::map<std::uint32_t, protocol::MetadataMessage> by_version;
  for (const protocol::MetadataMessage& m : got.metadata) by_version[m.metadata_version] = m;
  ASSERT_EQ(frames.size(), reference.size());
  for (std::size_t t = 0; t < frames.size(); ++t) {
    const auto it = by_version.find(frames[t].metadata_version);
    ASSERT_NE(it, by_version.end()) << "frame " << t << " names unpublished metadata";
    EXPECT_EQ(it->second.model_version, reference[t].model_version) << "frame " << t;
    EXPECT_EQ(it->second.model_state, reference[t].model_version > 0
                                          ? protocol::ModelState::ready
                                          : protocol::ModelState::collecting);
  }
}

TEST(DaemonEndToEnd, TennisServeMatchesStreamingFillerWithDefaultSettings) {
  const std::optional<Recording> recording = load_recording(tennis);
  ASSERT_TRUE(recording);
  const std::ptrdiff_t T = recording->frames_mm.rows();
  ASSERT_GT(T, 1000);
  ASSERT_TRUE(recording->frames_mm.array().isNaN().any()) << "the test needs a file with gaps";

  const Config config = loopback_config();
  const Collected got = stream_through_daemon(config, *recording, "serve", 4.0);
  std::int64_t late_swaps = 0;
  const engine::StreamingOptions options =
      as_served(stream_options(config, recording->rate_hz), got, &late_swaps);
  ASSERT_GT(options.refit_interval_frames, 0) << "defaults refit: the test covers the swaps";
  // Paced, the daemon keeps the frame-count schedule unless the machine is overloaded; either
  // way the reference below reproduces what it served.
  std::printf("late swaps %lld, model %s\n", static_cast<long long>(late_swaps),
              got.status.back().details["model"].dump().c_str());
  const ReferenceRun reference = run_reference(recording->frames_mm, options);
  // At least one refit swap is covered; how many fits finish before the stream ends depends on
  // the machine (a sanitizer build on a loaded machine finishes fewer).
  ASSERT_GE(reference.live.back().model_version, 2U) << "a refit swap expected";

  ASSERT_TRUE(got.eos);
  EXPECT_EQ(got.eos->frame_count, static_cast<std::uint64_t>(T));
  EXPECT_FALSE(got.frame_before_metadata);
  ASSERT_FALSE(got.metadata.empty());
  EXPECT_EQ(got.metadata.front().marker_names, recording->names);
  expect_frames_match(got.live, reference.live, false, tol_mm);
  expect_frames_match(got.smoothed, reference.smoothed, true, tol_mm);
  expect_model_versions(got, got.live, reference.live);
  expect_model_versions(got, got.smoothed, reference.smoothed);

  // Warm-up frames went out before any model (version 0) on both topics, missing markers
  // filled by the relational fill (the comparison above checked their values); this recording
  // has no gap in its warm-up.
  for (std::ptrdiff_t t = 0; t < options.warmup_frames; ++t) {
    for (protocol::MarkerState s : got.live[static_cast<std::size_t>(t)].states) {
      EXPECT_TRUE(s == protocol::MarkerState::observed || s == protocol::MarkerState::missing);
    }
  }
  EXPECT_EQ(reference.smoothed.front().model_version, 0U);
  std::size_t filled = 0;
  for (const protocol::FrameMessage& f : got.smoothed) {
    for (protocol::MarkerState s : f.states) filled += s == protocol::MarkerState::filled_smoothed;
  }
  EXPECT_GT(filled, 0U);

  ASSERT_FALSE(got.status.empty());
  const nlohmann::json& details = got.status.back().details;
  EXPECT_EQ(details["frames_in"], T);
  EXPECT_EQ(details["live_out"], T);
  EXPECT_EQ(details["smoothed_out"], T);
  EXPECT_EQ(details["model"]["version"], reference.live.back().model_version);
  EXPECT_GT(details["model"]["rank"].get<int>(), 0);
  EXPECT_EQ(details["latency"]["live"]["count"], T);
  EXPECT_GT(details["latency"]["live"]["p50_ns"].get<std::int64_t>(), 0);
  EXPECT_GE(details["latency"]["smoothed"]["p99_ns"].get<std::int64_t>(),
            details["latency"]["live"]["p50_ns"].get<std::int64_t>());
  std::printf(
      "markerfilld latency (receive -> publish), %lld frames: live p50 %lld ns p99 %lld "
      "ns, smoothed p50 %lld ns p99 %lld ns\n",
      static_cast<long long>(T), details["latency"]["live"]["p50_ns"].get<long long>(),
      details["latency"]["live"]["p99_ns"].get<long long>(),
      details["latency"]["smoothed"]["p50_ns"].get<long long>(),
      details["latency"]["smoothed"]["p99_ns"].get<long long>());
  for (const protocol::FrameMessage& f : got.live) {
    EXPECT_GE(f.publish_time_ns, f.receive_time_ns);
    EXPECT_GT(f.receive_time_ns, 0);
  }
}

TEST(DaemonEndToEnd, ExplicitLagAndWarmupWithoutRefitsMatchTheFillCommandSettings) {
  const std::optional<Recording> recording = load_recording(tennis, 500);
  ASSERT_TRUE(recording);
  Config config = loopback_config();
  config.lag_frames = 7;
  config.warmup_frames = 150;
  config.refit = false;
  const Collected got = stream_through_daemon(config, *recording, "serve.lag7");
  // What `markerfill fill --lag 7 --warmup 150` builds.
  engine::StreamingOptions options;
  options.lag_frames = 7;
  options.warmup_frames = 150;
  options = as_served(options, got);
  const ReferenceRun reference = run_reference(recording->frames_mm, options);
  ASSERT_TRUE(got.eos);
  expect_frames_match(got.live, reference.live, false, tol_mm);
  expect_frames_match(got.smoothed, reference.smoothed, true, tol_mm);
  ASSERT_FALSE(got.status.empty());
  EXPECT_EQ(got.status.back().details["lag_frames"], 7);
  EXPECT_EQ(got.status.back().details["warmup_frames"], 150);
}

TEST(DaemonEndToEnd, TwoConcurrentStreamsWithDifferentMarkerSetsDoNotInterfere) {
  const std::optional<Recording> a = load_recording(tennis, 400);
  const std::optional<Recording> b = load_recording("codamotion_ADemo1_float.c3d", 500);
  ASSERT_TRUE(a && b);
  ASSERT_NE(a->names.size(), b->names.size());
  const Config config = loopback_config();
  DaemonThread daemon(config);
  ASSERT_TRUE(daemon.ok());
  zmq::context_t context;
  Subscriber sub_a(context, daemon.output(), {"a/"});
  Subscriber sub_b(context, daemon.output(), {"b/"});
  ASSERT_TRUE(sub_a.wait_until_connected(5s));
  ASSERT_TRUE(sub_b.wait_until_connected(5s));

  auto produce = [&](const std::string& stream, const Recording& r) {
    Producer producer(context, daemon.input());
    producer.send_metadata(stream, r);
    for (std::ptrdiff_t t = 0; t < r.frames_mm.rows(); ++t) {
      producer.send_frame(stream, r, t, static_cast<std::uint64_t>(t));
    }
    producer.send_end(stream, static_cast<std::uint64_t>(r.frames_mm.rows()), 0);
  };
  std::thread producer_a(produce, "a", std::cref(*a));
  std::thread producer_b(produce, "b", std::cref(*b));
  const Collected got_a = collect_until_eos(sub_a, "a", 5s, 60s);
  const Collected got_b = collect_until_eos(sub_b, "b", 5s, 60s);
  producer_a.join();
  producer_b.join();

  for (const auto& [got, r] : {std::pair{&got_a, &*a}, std::pair{&got_b, &*b}}) {
    const ReferenceRun reference =
        run_reference(r->frames_mm, as_served(stream_options(config, r->rate_hz), *got));
    ASSERT_TRUE(got->eos);
    expect_frames_match(got->live, reference.live, false, tol_mm);
    expect_frames_match(got->smoothed, reference.smoothed, true, tol_mm);
    ASSERT_FALSE(got->metadata.empty());
    EXPECT_EQ(got->metadata.back().marker_names, r->names);
  }
}

TEST(DaemonEndToEnd, LateSubscriberGetsMetadataWithinOneSecond) {
  const std::optional<Recording> recording = load_recording(tennis, 50);
  ASSERT_TRUE(recording);
  Config config = loopback_config();
  config.metadata_interval_ms = 600'000;  // only the subscription can trigger it in time
  DaemonThread daemon(config);
  ASSERT_TRUE(daemon.ok());
  zmq::context_t context;
  {
    Subscriber early(context, daemon.output(), {"late/"});
    ASSERT_TRUE(early.wait_until_connected(5s));
    Producer producer(context, daemon.input());
    producer.send_metadata("late", *recording);
    for (std::ptrdiff_t t = 0; t < 20; ++t) {
      producer.send_frame("late", *recording, t, static_cast<std::uint64_t>(t));
    }
    // Wait until the daemon has processed the frames (their live output arrives).
    std::size_t live = 0;
    for (int i = 0; i < 200 && live < 20; ++i) {
      std::optional<Received> r = early.receive(2s);
      if (!r) break;
      live += r->topic == "late/live";
    }
    ASSERT_EQ(live, 20U);
  }
  for (const char* prefix : {"late/meta", "late/"}) {
    const auto start = std::chrono::steady_clock::now();
    Subscriber late(context, daemon.output(), {prefix});
    std::optional<protocol::MetadataMessage> metadata;
    while (!metadata && std::chrono::steady_clock::now() - start < 1s) {
      std::optional<Received> r = late.receive(100ms);
      if (r && std::holds_alternative<protocol::MetadataMessage>(r->message)) {
        metadata = std::get<protocol::MetadataMessage>(r->message);
      }
    }
    ASSERT_TRUE(metadata) << "no metadata within 1 s for subscription " << prefix;
    EXPECT_EQ(metadata->stream, "late");
    EXPECT_EQ(metadata->marker_names, recording->names);
    EXPECT_NE(metadata->session_id, 0U);
  }
}

TEST(DaemonEndToEnd, IdleStreamPublishesItsPendingSmoothedFrames) {
  const std::optional<Recording> recording = load_recording(tennis, 160);
  ASSERT_TRUE(recording);
  Config config = loopback_config();
  config.idle_timeout_ms = 200;
  config.lag_frames = 30;
  config.warmup_frames = 100;
  DaemonThread daemon(config);
  ASSERT_TRUE(daemon.ok());
  zmq::context_t context;
  Subscriber subscriber(context, daemon.output(), {"idle/smoothed"});
  ASSERT_TRUE(subscriber.wait_until_connected(5s));
  Producer producer(context, daemon.input());
  producer.send_metadata("idle", *recording);
  const std::ptrdiff_t T = recording->frames_mm.rows();
  for (std::ptrdiff_t t = 0; t < T; ++t) {
    producer.send_frame("idle", *recording, t, static_cast<std::uint64_t>(t));
  }
  // No end of stream: the last 30 frames only leave through the idle flush.
  std::vector<std::uint64_t> sequences;
  const auto start = std::chrono::steady_clock::now();
  while (sequences.size() < static_cast<std::size_t>(T) &&
         std::chrono::steady_clock::now() - start < 10s) {
    std::optional<Received> r = subscriber.receive(2s);
    if (!r) break;
    if (const auto* f = std::get_if<protocol::FrameMessage>(&r->message)) {
      sequences.push_back(f->sequence);
    }
  }
  ASSERT_EQ(sequences.size(), static_cast<std::size_t>(T));
  for (std::size_t t = 0; t < sequences.size(); ++t) EXPECT_EQ(sequences[t], t);
  daemon.stop();
  const StreamProcessor& processor = *daemon.daemon().streams().at("idle");
  EXPECT_EQ(processor.counters().idle_flushes, 1U);
  EXPECT_EQ(processor.counters().smoothed_out, static_cast<std::uint64_t>(T));
}

TEST(DaemonEndToEnd, ChangedMarkerSetStartsANewModelAndMetadataVersion) {
  const std::optional<Recording> full = load_recording(tennis, 300);
  ASSERT_TRUE(full);
  Recording fewer = *full;  // the first 30 markers only
  fewer.names.resize(30);
  fewer.frames_mm = full->frames_mm.leftCols(90);
  Config config = loopback_config();
  config.warmup_frames = 100;
  DaemonThread daemon(config);
  ASSERT_TRUE(daemon.ok());
  zmq::context_t context;
  Subscriber subscriber(context, daemon.output(), {"change/"});
  ASSERT_TRUE(subscriber.wait_until_connected(5s));
  Producer producer(context, daemon.input());
  producer.send_metadata("change", *full, 1);
  for (std::ptrdiff_t t = 0; t < 150; ++t) producer.send_frame("change", *full, t, t, 1);
  producer.send_metadata("change", fewer, 2);
  for (std::ptrdiff_t t = 150; t < 300; ++t) producer.send_frame("change", fewer, t, t, 2);
  producer.send_end("change", 300, 0);
  const Collected got = collect_until_eos(subscriber, "change", 5s, 60s);
  ASSERT_TRUE(got.eos);
  ASSERT_EQ(got.live.size(), 300U);
  ASSERT_EQ(got.smoothed.size(), 300U);
  for (std::size_t t = 0; t < 300; ++t) {
    EXPECT_EQ(got.smoothed[t].sequence, t);
    EXPECT_EQ(got.smoothed[t].marker_count(), t < 150 ? 39U : 30U);
  }
  // Each marker set is its own StreamingFiller from its first frame.
  const engine::StreamingOptions options = as_served(stream_options(config, full->rate_hz), got);
  const ReferenceRun second = run_reference(fewer.frames_mm.bottomRows(150), options);
  for (std::size_t t = 0; t < 150; ++t) {
    ASSERT_EQ(got.smoothed[150 + t].states.size(), second.smoothed[t].states.size());
    for (std::size_t i = 0; i < got.smoothed[150 + t].positions_mm.size(); ++i) {
      const double w = second.smoothed[t].positions(static_cast<Eigen::Index>(i));
      const double g = got.smoothed[150 + t].positions_mm[i];
      ASSERT_TRUE(std::isnan(w) ? std::isnan(g) : std::abs(g - w) <= tol_mm) << t << " " << i;
    }
  }
  EXPECT_GT(got.smoothed[150].metadata_version, got.smoothed[149].metadata_version);
  std::map<std::uint32_t, std::size_t> names_by_version;
  for (const protocol::MetadataMessage& m : got.metadata) {
    names_by_version[m.metadata_version] = m.marker_names.size();
  }
  EXPECT_EQ(names_by_version.at(got.smoothed[149].metadata_version), 39U);
  EXPECT_EQ(names_by_version.at(got.smoothed[150].metadata_version), 30U);
  ASSERT_FALSE(got.status.empty());
  EXPECT_EQ(got.status.back().details["marker_set_changes"], 1);
}

}  // namespace
}  // namespace markerfill::server::test

namespace markerfill::server::test {
namespace {

using namespace std::chrono_literals;

// An output sink without a socket: it sees every message the daemon publishes.
class CountingSink final : public OutputSink {
 public:
  bool publish(std::string_view topic, std::span<const std::byte> payload) override {
    ++(*counts)[std::string(topic)];
    protocol::FrameMessage frame;
    if (topic.ends_with("/smoothed") && protocol::decode_frame_into(payload, frame).ok()) {
      smoothed_sequences->push_back(frame.sequence);
    }
    return true;
  }
  [[nodiscard]] const std::string& endpoint() const override { return name_; }
  [[nodiscard]] nlohmann::json status() const override { return {{"kind", "counting"}}; }

  std::shared_ptr<std::map<std::string, int>> counts =
      std::make_shared<std::map<std::string, int>>();
  std::shared_ptr<std::vector<std::uint64_t>> smoothed_sequences =
      std::make_shared<std::vector<std::uint64_t>>();

 private:
  std::string name_ = "counting";
};

TEST(DaemonEndToEnd, AnAttachedOutputSinkGetsWhatTheXpubGets) {
  const std::optional<Recording> recording =
      load_recording("ktk_derrick_tennis-serve-nan.c3d", 300);
  ASSERT_TRUE(recording);
  Daemon daemon(loopback_config());
  auto sink = std::make_unique<CountingSink>();
  const auto counts = sink->counts;
  const auto smoothed = sink->smoothed_sequences;
  daemon.attach(std::move(sink));
  ASSERT_TRUE(daemon.bind());
  std::thread runner([&] { daemon.run(); });
  zmq::context_t context;
  Subscriber subscriber(context, daemon.output_endpoint(), {"sink/"});
  ASSERT_TRUE(subscriber.wait_until_connected(5s));
  Producer producer(context, daemon.input_endpoint());
  producer.send_metadata("sink", *recording);
  const auto T = static_cast<std::ptrdiff_t>(recording->frames_mm.rows());
  for (std::ptrdiff_t t = 0; t < T; ++t) {
    producer.send_frame("sink", *recording, t, static_cast<std::uint64_t>(t));
  }
  producer.send_end("sink", static_cast<std::uint64_t>(T), 0);
  const Collected got = collect_until_eos(subscriber, "sink", 5s, 30s);
  daemon.request_stop();
  runner.join();
  ASSERT_TRUE(got.eos);
  EXPECT_EQ((*counts)["sink/live"], T);
  EXPECT_EQ((*counts)["sink/smoothed"], T);
  EXPECT_EQ((*counts)["sink/eos"], 1);
  EXPECT_GE((*counts)["sink/meta"], 1);
  EXPECT_GE((*counts)["$daemon/status"], 1);
  ASSERT_EQ(smoothed->size(), static_cast<std::size_t>(T));
  for (std::ptrdiff_t t = 0; t < T; ++t) EXPECT_EQ((*smoothed)[static_cast<std::size_t>(t)], t);
  EXPECT_EQ(got.smoothed.size(), static_cast<std::size_t>(T));
}

}  // namespace
}  // namespace markerfill::server::test
