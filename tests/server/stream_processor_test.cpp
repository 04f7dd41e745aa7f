// StreamProcessor without sockets: a recording Publisher stands in for the XPUB socket.
#include "markerfill/server/stream_processor.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>

#include "markerfill/protocol/codec.hpp"
#include "markerfill/protocol/topic.hpp"

namespace markerfill::server {
namespace {

class RecordingPublisher final : public Publisher {
 public:
  bool publish(std::string_view topic, std::span<const std::byte> payload) override {
    if (drop_frames && (topic.ends_with("/live") || topic.ends_with("/smoothed"))) return false;
    protocol::DecodeResult<protocol::Message> decoded = protocol::decode(payload);
    EXPECT_TRUE(decoded.ok());
    if (decoded) messages.emplace_back(std::string(topic), std::move(decoded).value());
    return true;
  }
  std::vector<std::pair<std::string, protocol::Message>> messages;
  bool drop_frames = false;
};

protocol::MetadataMessage metadata_for(std::size_t markers, double rate_hz) {
  protocol::MetadataMessage m;
  m.stream = "s";
  m.metadata_version = 1;
  m.rate_hz = rate_hz;
  for (std::size_t k = 0; k < markers; ++k) {
    std::string name = "M";  // not "M" + to_string: GCC 12 -Wrestrict false positive at -O3
    name += std::to_string(k);
    m.marker_names.push_back(name);
  }
  return m;
}

// Markers on a rigid-ish body moving smoothly, with random gaps.
protocol::FrameMessage synthetic_frame(std::size_t markers, std::int64_t t, std::mt19937_64& rng,
                                       double gap_probability) {
  protocol::FrameMessage f;
  f.stream = "s";
  f.sequence = static_cast<std::uint64_t>(t);
  f.source_frame = t;
  f.metadata_version = 1;
  std::bernoulli_distribution gap(gap_probability);
  const double phase = 0.05 * static_cast<double>(t);
  for (std::size_t k = 0; k < markers; ++k) {
    const double a = static_cast<double>(k);
    const bool missing = gap(rng);
    f.positions_mm.push_back(missing ? std::nan("") : 100 * std::cos(phase) + 10 * a);
    f.positions_mm.push_back(missing ? std::nan("") : 100 * std::sin(phase) - 5 * a);
    f.positions_mm.push_back(missing ? std::nan("") : 1000 + 20 * std::sin(2 * phase) + a);
    f.states.push_back(protocol::MarkerState::unset);
  }
  return f;
}

TEST(StreamProcessor, EveryInputFrameGivesOneLiveAndOneSmoothedFrameInOrder) {
  for (std::uint64_t seed = 1; seed <= 12; ++seed) {
    std::mt19937_64 rng(seed);
    const std::size_t markers = 3 + seed % 6;
    const std::int64_t frames = 20 + static_cast<std::int64_t>(rng() % 150);
    Config config;
    config.warmup_frames = 5 + static_cast<std::int64_t>(rng() % 40);
    config.lag_frames = static_cast<std::int64_t>(rng() % 12);
    RecordingPublisher publisher;
    StreamProcessor processor("s", 42, config, publisher);
    processor.on_metadata(metadata_for(markers, 100.0));
    for (std::int64_t t = 0; t < frames; ++t) {
      protocol::FrameMessage f = synthetic_frame(markers, t, rng, 0.1);
      processor.on_frame(f, Timestamp{1000 + t, 1000 + t});
    }
    processor.on_end_of_stream(protocol::EndOfStreamMessage{"s", 0, 7, 9});

    std::uint64_t next_live = 0;
    std::uint64_t next_smoothed = 0;
    std::uint32_t newest_metadata = 0;
    bool saw_eos = false;
    long filled_samples = 0;
    for (const auto& [topic, message] : publisher.messages) {
      if (const auto* m = std::get_if<protocol::MetadataMessage>(&message)) {
        EXPECT_EQ(topic, "s/meta");
        EXPECT_EQ(m->session_id, 42U);
        newest_metadata = std::max(newest_metadata, m->metadata_version);
      } else if (const auto* f = std::get_if<protocol::FrameMessage>(&message)) {
        EXPECT_FALSE(saw_eos);
        EXPECT_LE(f->metadata_version, newest_metadata) << "frame before its metadata";
        EXPECT_EQ(f->session_id, 42U);
        EXPECT_EQ(f->marker_count(), markers);
        EXPECT_EQ(f->sequence, f->smoothed ? next_smoothed++ : next_live++);
        EXPECT_EQ(topic, f->smoothed ? "s/smoothed" : "s/live");
        EXPECT_LE(f->receive_time_ns, f->publish_time_ns);
        for (std::size_t k = 0; k < f->marker_count(); ++k) {
          const protocol::MarkerState state = f->states[k];
          const bool estimated = state == protocol::MarkerState::filled_live ||
                                 state == protocol::MarkerState::filled_smoothed;
          // Estimates name at least one predictor; nothing else names any.
          EXPECT_EQ(f->predictor(k) != 0, estimated) << "marker " << k;
          EXPECT_EQ(f->predictor(k) & ~protocol::predictor_bits_defined, 0);
          filled_samples += estimated ? 1 : 0;
        }
        if (f->smoothed) {
          EXPECT_LE(next_smoothed, next_live);
        }
      } else if (const auto* e = std::get_if<protocol::EndOfStreamMessage>(&message)) {
        EXPECT_EQ(e->frame_count, static_cast<std::uint64_t>(frames));  // published, not sent
        EXPECT_EQ(e->last_source_frame, 9);
        EXPECT_EQ(e->session_id, 42U);
        saw_eos = true;
      }
    }
    EXPECT_TRUE(saw_eos);
    EXPECT_EQ(next_live, static_cast<std::uint64_t>(frames)) << "seed " << seed;
    EXPECT_EQ(next_smoothed, static_cast<std::uint64_t>(frames)) << "seed " << seed;
    ASSERT_TRUE(std::holds_alternative<protocol::StatusMessage>(publisher.messages.back().second));
    EXPECT_EQ(processor.counters().live_out, static_cast<std::uint64_t>(frames));
    if (frames > *config.warmup_frames + 5) {
      EXPECT_GT(filled_samples, 0) << "seed " << seed;
    }
    // The status repeats where the stream ended, for subscribers that lost the EndOfStream.
    const nlohmann::json ended = std::get<protocol::StatusMessage>(publisher.messages.back().second)
                                     .details["end_of_stream"];
    EXPECT_EQ(ended["frame_count"], 7);
    EXPECT_EQ(ended["last_sequence"], frames - 1);
    protocol::FrameMessage next = synthetic_frame(markers, 0, rng, 0.0);
    processor.on_frame(next, Timestamp{1, 1});
    EXPECT_FALSE(processor.status(0).details.contains("end_of_stream"));
  }
}

TEST(StreamProcessor, FramesWithoutMetadataAreRejectedAndCounted) {
  Config config;
  RecordingPublisher publisher;
  StreamProcessor processor("s", 1, config, publisher);
  std::mt19937_64 rng(3);
  protocol::FrameMessage f = synthetic_frame(4, 0, rng, 0.0);
  processor.on_frame(f, Timestamp{1, 1});
  EXPECT_EQ(processor.counters().rejected_frames.get("no_metadata"), 1U);
  EXPECT_TRUE(publisher.messages.empty());
}

TEST(StreamProcessor, PublisherDropsAreCountedNotFatal) {
  Config config;
  config.warmup_frames = 10;
  config.lag_frames = 2;
  RecordingPublisher publisher;
  publisher.drop_frames = true;
  StreamProcessor processor("s", 1, config, publisher);
  processor.on_metadata(metadata_for(4, 50.0));
  std::mt19937_64 rng(5);
  for (std::int64_t t = 0; t < 30; ++t) {
    protocol::FrameMessage f = synthetic_frame(4, t, rng, 0.05);
    processor.on_frame(f, Timestamp{t, t});
  }
  processor.flush();
  EXPECT_EQ(processor.counters().live_dropped, 30U);
  EXPECT_EQ(processor.counters().smoothed_dropped, 30U);
  EXPECT_EQ(processor.counters().live_out, 0U);
  EXPECT_EQ(processor.status(0).details["dropped"]["live"], 30);
}

TEST(StreamProcessor, SourceRestartIsCountedAndAccepted) {
  Config config;
  config.warmup_frames = 10;
  RecordingPublisher publisher;
  StreamProcessor processor("s", 1, config, publisher);
  processor.on_metadata(metadata_for(3, 50.0));
  std::mt19937_64 rng(9);
  for (std::int64_t t : {0, 1, 2, 3, 0, 1, 1, 5}) {
    protocol::FrameMessage f = synthetic_frame(3, t, rng, 0.0);
    processor.on_frame(f, Timestamp{1, 1});
  }
  const StreamCounters& c = processor.counters();
  EXPECT_EQ(c.source_restarts, 1U);
  EXPECT_EQ(c.duplicates, 1U);
  EXPECT_EQ(c.sequence_gaps, 1U);
  EXPECT_EQ(c.frames_lost, 3U);
  EXPECT_EQ(c.frames_accepted, 7U);
}

// The status carries the model schedule entries no earlier status carried, not only the newest
// 32: a subscriber that gets every status has the whole schedule however many swaps happen
// between two statuses (a replay at --rate max).
TEST(StreamProcessor, EveryStatusCarriesTheScheduleEntriesNotSentBefore) {
  Config config;
  config.warmup_frames = 20;
  config.lag_frames = 4;
  RecordingPublisher publisher;
  StreamProcessor processor("s", 1, config, publisher);
  processor.on_metadata(metadata_for(3, 50.0));
  std::mt19937_64 rng(3);
  std::map<std::uint32_t, nlohmann::json> seen;  // version -> span, over every status
  std::size_t largest = 0;
  std::int64_t t = 0;
  for (int round = 0; round < 3; ++round) {
    for (int i = 0; i < 3000; ++i, ++t) {
      protocol::FrameMessage f = synthetic_frame(3, t, rng, 0.05);
      processor.on_frame(f, Timestamp{1, 1});
    }
    publisher.messages.clear();
    processor.publish_status(1);
    ASSERT_EQ(publisher.messages.size(), 1U);
    const auto& status = std::get<protocol::StatusMessage>(publisher.messages[0].second);
    const nlohmann::json& spans = status.details["model"]["schedule"];
    largest = std::max(largest, spans.size());
    for (const nlohmann::json& span : spans) seen[span["version"].get<std::uint32_t>()] = span;
  }
  const std::uint32_t refits = processor.status(1).details["model"]["refits"].get<std::uint32_t>();
  ASSERT_GT(largest, 32U) << "too few swaps between statuses to test anything";
  // Versions 1 .. newest, each once, none missing.
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.begin()->first, 1U);
  EXPECT_EQ(seen.size(), static_cast<std::size_t>(seen.rbegin()->first));
  EXPECT_GE(seen.size(), refits);
  // A status with nothing new still carries the newest entries.
  publisher.messages.clear();
  processor.publish_status(2);
  const auto& again = std::get<protocol::StatusMessage>(publisher.messages.at(0).second);
  EXPECT_EQ(again.details["model"]["schedule"].size(), std::min<std::size_t>(32, seen.size()));
}

// The latency figures start at receipt; the capture → receipt age is what shows an input
// backlog (frames that waited in the socket before the daemon read them).
TEST(StreamProcessor, StatusReportsTheCaptureToReceiptAge) {
  Config config;
  config.warmup_frames = 10;
  RecordingPublisher publisher;
  StreamProcessor processor("s", 1, config, publisher);
  processor.on_metadata(metadata_for(3, 50.0));
  std::mt19937_64 rng(4);
  const std::int64_t capture0 = 1'700'000'000'000'000'000;
  for (std::int64_t t = 0; t < 100; ++t) {
    protocol::FrameMessage f = synthetic_frame(3, t, rng, 0.0);
    f.capture_time_ns = capture0 + t * 20'000'000;
    // Read 1.5 s after capture: behind by that much.
    processor.on_frame(f, Timestamp{f.capture_time_ns + 1'500'000'000, steady_time_ns()});
  }
  protocol::FrameMessage unstamped = synthetic_frame(3, 100, rng, 0.0);  // no capture time
  processor.on_frame(unstamped, Timestamp{capture0, steady_time_ns()});
  const nlohmann::json age = processor.status(1).details["latency"]["capture_to_receipt"];
  EXPECT_EQ(age["count"].get<std::uint64_t>(), 100U);
  const double p50 = age["p50_ns"].get<double>();
  EXPECT_GT(p50, 1.3e9);
  EXPECT_LT(p50, 1.7e9);
  // The receipt → publish latency knows nothing of it.
  EXPECT_LT(processor.status(1).details["latency"]["live"]["p50_ns"].get<double>(), 1e9);
}

// The EndOfStream the daemon forwards counts the frames it published in the run (rejected and
// duplicate input frames are not among them), not the producer's count.
TEST(StreamProcessor, ForwardedEndOfStreamCountsThePublishedFrames) {
  Config config;
  config.warmup_frames = 10;
  RecordingPublisher publisher;
  StreamProcessor processor("s", 1, config, publisher);
  for (int run = 0; run < 2; ++run) {
    processor.on_metadata(metadata_for(3, 50.0));
    std::mt19937_64 rng(5);
    for (std::int64_t t : {0, 1, 2, 2, 3, 4, 4, 5}) {  // two duplicates
      protocol::FrameMessage f = synthetic_frame(3, t, rng, 0.0);
      processor.on_frame(f, Timestamp{1, 1});
    }
    protocol::FrameMessage short_frame = synthetic_frame(2, 6, rng, 0.0);  // wrong marker count
    processor.on_frame(short_frame, Timestamp{1, 1});
    publisher.messages.clear();
    protocol::EndOfStreamMessage eos;
    eos.stream = "s";
    eos.frame_count = 9;
    eos.last_source_frame = 6;
    processor.on_end_of_stream(eos);
    std::optional<std::uint64_t> forwarded;
    for (const auto& [topic, message] : publisher.messages) {
      if (const auto* end = std::get_if<protocol::EndOfStreamMessage>(&message)) {
        forwarded = end->frame_count;
      }
    }
    ASSERT_TRUE(forwarded) << "run " << run;
    EXPECT_EQ(*forwarded, 6U) << "run " << run;  // per run, not since the stream began
  }
}

}  // namespace
}  // namespace markerfill::server
