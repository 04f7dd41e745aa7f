// SourceClock: a capture system's clock as our capture time. Properties over random delivery
// delays, and the cases that re-anchor or give up on the source clock.
#include "markerfill/bridges/source_clock.hpp"

#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <vector>

namespace markerfill::bridges {
namespace {

constexpr std::int64_t unix_start_ns = 1'700'000'000'000'000'000;

struct Delivery {
  std::int64_t source_ns;
  std::int64_t receive_ns;
};

// Frames at `rate_hz` on the source clock (starting at `source_start_ns`), each received after
// the fixed path delay plus a random queueing delay (exponential, mean `jitter_ns`).
std::vector<Delivery> deliveries(std::uint32_t seed, int frames, double rate_hz,
                                 std::int64_t source_start_ns, std::int64_t path_ns,
                                 double jitter_ns) {
  std::mt19937 random(seed);
  std::exponential_distribution<double> queueing(1.0 / jitter_ns);
  std::vector<Delivery> out;
  for (int i = 0; i < frames; ++i) {
    const auto t = static_cast<std::int64_t>(static_cast<double>(i) * 1e9 / rate_hz);
    out.push_back({source_start_ns + t,
                   unix_start_ns + t + path_ns + static_cast<std::int64_t>(queueing(random))});
  }
  return out;
}

TEST(SourceClock, CaptureTimesKeepTheSourceSpacingAndNeverFollowTheirReceipt) {
  for (std::uint32_t seed = 1; seed <= 40; ++seed) {
    const double rate_hz = 50.0 + 10.0 * seed;
    const std::vector<Delivery> in =
        deliveries(seed, 2000, rate_hz, 5'000'000'000LL * seed, 300'000, 150'000.0 * seed);
    SourceClock clock;
    std::vector<std::int64_t> capture;
    for (const Delivery& d : in) {
      capture.push_back(clock.capture_time_ns(d.source_ns, d.source_ns, d.receive_ns));
      ASSERT_LE(capture.back(), d.receive_ns) << "seed " << seed;
    }
    // Between re-anchors the spacing is the source's exactly; each re-anchor moves the offset
    // towards the fastest delivery, so there are few of them and the final offset is within
    // the fastest delivery's queueing delay of the path delay.
    std::uint64_t anchors = 1;
    for (std::size_t i = 1; i < in.size(); ++i) {
      const std::int64_t step = capture[i] - capture[i - 1];
      const std::int64_t source_step = in[i].source_ns - in[i - 1].source_ns;
      if (step != source_step) {
        ++anchors;
        EXPECT_LT(step, source_step) << "seed " << seed << " frame " << i;
      }
    }
    EXPECT_EQ(clock.anchors(), anchors) << "seed " << seed;
    EXPECT_LT(clock.anchors(), 60u) << "seed " << seed;
    std::int64_t fastest = in[0].receive_ns - in[0].source_ns;
    for (const Delivery& d : in) fastest = std::min(fastest, d.receive_ns - d.source_ns);
    const std::int64_t final_offset = capture.back() - in.back().source_ns;
    EXPECT_EQ(final_offset, fastest) << "seed " << seed;
  }
}

TEST(SourceClock, AClockThatGoesBackOrJumpsFarAheadReAnchors) {
  SourceClock clock;
  const std::int64_t a = clock.capture_time_ns(1'000'000, 1'000'000, unix_start_ns);
  EXPECT_EQ(a, unix_start_ns);
  // 10 ms later on both clocks, received 2 ms late: the source's spacing.
  EXPECT_EQ(clock.capture_time_ns(11'000'000, 11'000'000, unix_start_ns + 12'000'000),
            unix_start_ns + 10'000'000);
  EXPECT_EQ(clock.anchors(), 1u);
  // A new measurement: the source clock restarts at zero.
  EXPECT_EQ(clock.capture_time_ns(0, 0, unix_start_ns + 5'000'000'000LL),
            unix_start_ns + 5'000'000'000LL);
  EXPECT_EQ(clock.anchors(), 2u);
  // 60 s ahead on the source clock after 1 s here: not the same clock any more.
  EXPECT_EQ(
      clock.capture_time_ns(60'000'000'000LL, 60'000'000'000LL, unix_start_ns + 6'000'000'000LL),
      unix_start_ns + 6'000'000'000LL);
  EXPECT_EQ(clock.anchors(), 3u);
}

TEST(SourceClock, ExposureBeforeTransmissionIsKeptAndAStuckClockGivesReceiveTimes) {
  SourceClock clock;
  // Mid-exposure 4 ms before transmission: the capture time is 4 ms before the anchor.
  EXPECT_EQ(clock.capture_time_ns(6'000'000, 10'000'000, unix_start_ns), unix_start_ns - 4'000'000);
  // A source that stamps every frame alike (no clock): receive times, no re-anchor.
  EXPECT_EQ(clock.capture_time_ns(6'000'000, 10'000'000, unix_start_ns + 8'000'000),
            unix_start_ns + 8'000'000);
  EXPECT_EQ(clock.anchors(), 1u);
}

}  // namespace
}  // namespace markerfill::bridges
