// Model schedule of the streaming filler: fits through launchers, swaps, late swaps and their
// reproduction.
#include <gtest/gtest.h>

#include <deque>
#include <future>
#include <memory>
#include <thread>

#include "markerfill/engine/streaming_fill.hpp"
#include "synthetic.hpp"

namespace markerfill::engine {
namespace {

using Fit = std::function<std::optional<SubspaceModel>()>;

FrameMatrix gappy_stream(unsigned seed) {
  FrameMatrix y = testing::low_rank_motion(600, 10, 4, 1.0, seed);
  testing::punch_gap(y, 1, 20, 40);  // inside the warm-up
  testing::punch_gap(y, 4, 150, 90);
  testing::punch_gap(y, 7, 300, 120);
  testing::punch_gap(y, 2, 310, 30);
  for (Eigen::Index t = 400; t < 404; ++t) y.row(t).setConstant(std::nan(""));
  return y;
}

StreamingOptions schedule_options() {
  StreamingOptions options = streaming_defaults(120.0, 0.25);
  options.warmup_frames = 120;
  options.refit_interval_frames = 50;
  options.refit_delay_frames = 9;
  options.first_fit_delay_frames = 11;
  return options;
}

struct StreamRun {
  std::vector<StreamFrame> live;
  std::vector<StreamFrame> smoothed;
  std::vector<ModelSpan> schedule;
  std::uint64_t late = 0;
};

StreamRun run(const FrameMatrix& y, const StreamingOptions& options, RefitLauncher launcher = {},
              const std::function<void(Eigen::Index)>& after_push = {}) {
  StreamingFiller filler(y.cols(), options, std::move(launcher));
  StreamRun r;
  for (Eigen::Index t = 0; t < y.rows(); ++t) {
    r.live.push_back(filler.push(y.row(t).transpose(), r.smoothed));
    if (after_push) after_push(t);
  }
  filler.flush(r.smoothed);
  r.schedule = filler.model_schedule();
  r.late = filler.late_swaps();
  return r;
}

void expect_identical(const std::vector<StreamFrame>& a, const std::vector<StreamFrame>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t t = 0; t < a.size(); ++t) {
    ASSERT_EQ(a[t].index, b[t].index);
    ASSERT_EQ(a[t].model_version, b[t].model_version) << t;
    ASSERT_EQ(a[t].states, b[t].states) << t;
    ASSERT_EQ(a[t].predictors, b[t].predictors) << t;
    for (Eigen::Index i = 0; i < a[t].positions.size(); ++i) {
      const double x = a[t].positions(i);
      const double z = b[t].positions(i);
      ASSERT_TRUE((std::isnan(x) && std::isnan(z)) || x == z)
          << "frame " << t << " coordinate " << i;
    }
    for (Eigen::Index k = 0; k < a[t].sd.size(); ++k) {
      const double x = a[t].sd(k);
      const double z = b[t].sd(k);
      ASSERT_TRUE((std::isnan(x) && std::isnan(z)) || x == z) << "frame " << t << " marker " << k;
    }
  }
}

// A launcher that runs the fit on a thread of its own and hands back a ready future: a worker
// that always keeps up. (It waits for the fit, so it serves only delays ≤ 4 × catch_up_steps
// + 1, where the job waits for no frame pushed after its launch.)
std::future<std::optional<SubspaceModel>> thread_keeping_up(Fit fit) {
  std::promise<std::optional<SubspaceModel>> promise;
  std::future<std::optional<SubspaceModel>> future = promise.get_future();
  std::thread worker([&promise, &fit]() { promise.set_value(fit()); });
  worker.join();
  return future;
}

TEST(StreamingSchedule, DeferredAsyncAndThreadLaunchersGiveIdenticalOutput) {
  for (unsigned seed = 1; seed <= 3; ++seed) {
    const FrameMatrix y = gappy_stream(seed);
    const StreamRun deferred = run(y, schedule_options());
    ASSERT_GE(deferred.schedule.size(), 5U);
    const StreamRun async = run(y, schedule_options(), [](Fit fit) {
      return std::async(std::launch::async, std::move(fit));
    });
    StreamingOptions never_block = schedule_options();
    never_block.never_block = true;
    const StreamRun threaded = run(y, never_block, thread_keeping_up);
    EXPECT_EQ(threaded.late, 0U);
    expect_identical(deferred.live, async.live);
    expect_identical(deferred.smoothed, async.smoothed);
    expect_identical(deferred.live, threaded.live);
    expect_identical(deferred.smoothed, threaded.smoothed);
  }
}

// With swap delays longer than the filler's own catch-up (4 × catch_up_steps), the job filters
// the frames pushed after its snapshot on its own thread (FrameInbox): the output is the same
// as with the fit run inline, and the swap comes within a few frames of its delay.
TEST(StreamingSchedule, JobsFilterTheFramesAfterTheirSnapshotOnTheirOwnThread) {
  StreamingOptions options = schedule_options();
  options.refit_delay_frames = 30;
  options.first_fit_delay_frames = 40;
  for (unsigned seed = 1; seed <= 3; ++seed) {
    const FrameMatrix y = gappy_stream(seed);
    const StreamRun deferred = run(y, options);
    ASSERT_GE(deferred.schedule.size(), 4U);
    const StreamRun async =
        run(y, options, [](Fit fit) { return std::async(std::launch::async, std::move(fit)); });
    expect_identical(deferred.live, async.live);
    expect_identical(deferred.smoothed, async.smoothed);
    for (std::size_t i = 0; i < async.schedule.size(); ++i) {
      const ModelSpan& span = async.schedule[i];
      const Eigen::Index delay =
          i == 0 ? options.first_fit_delay_frames : options.refit_delay_frames;
      EXPECT_GE(span.first_frame, span.snapshot_frame + delay);
      // The filler caught up on at most 4 × catch_up_steps frames, catch_up_steps − 1 net per
      // push.
      EXPECT_LE(span.first_frame, span.snapshot_frame + delay +
                                      4 * options.catch_up_steps / (options.catch_up_steps - 1) +
                                      1);
    }
  }
}

// A filler destroyed while its job waits for frames that will never come does not hang.
TEST(StreamingSchedule, DestroyingTheFillerReleasesAJobWaitingForFrames) {
  StreamingOptions options = schedule_options();
  options.first_fit_delay_frames = 60;
  const FrameMatrix y = gappy_stream(2);
  auto filler = std::make_unique<StreamingFiller>(
      y.cols(), options, [](Fit fit) { return std::async(std::launch::async, std::move(fit)); });
  std::vector<StreamFrame> smoothed;
  for (Eigen::Index t = 0; t < options.warmup_frames + 5; ++t)
    (void)filler->push(y.row(t).transpose(), smoothed);
  EXPECT_EQ(filler->model(), nullptr);
  filler.reset();  // hangs (and the test times out) unless the waiting job is released
  SUCCEED();
}

// The schedule is a function of frame counts: snapshots every interval from the end of the
// warm-up, each swap after its delay plus the catch-up on the frames since the snapshot.
TEST(StreamingSchedule, SwapsFollowTheFrameCountSchedule) {
  const FrameMatrix y = gappy_stream(5);
  const StreamingOptions options = schedule_options();
  const StreamRun r = run(y, options);
  ASSERT_GE(r.schedule.size(), 5U);
  EXPECT_EQ(r.schedule[0].snapshot_frame, options.warmup_frames - 1);
  for (std::size_t i = 0; i < r.schedule.size(); ++i) {
    const ModelSpan& s = r.schedule[i];
    EXPECT_EQ(s.version, i + 1);
    const Eigen::Index delay = i == 0 ? options.first_fit_delay_frames : options.refit_delay_frames;
    EXPECT_GE(s.first_frame, s.snapshot_frame + delay);
    // Catch-up: delay - 1 frames behind, catch_up_steps - 1 fewer every push.
    EXPECT_LE(s.first_frame,
              s.snapshot_frame + delay + (delay + 1) / (options.catch_up_steps - 1) + 1);
    if (i > 0) {
      EXPECT_GE(s.snapshot_frame, r.schedule[i - 1].first_frame);
    }
  }
  // Every live frame names the model of its span.
  std::size_t span = 0;
  for (const StreamFrame& f : r.live) {
    while (span < r.schedule.size() && r.schedule[span].first_frame <= f.index) ++span;
    EXPECT_EQ(f.model_version, span == 0 ? 0U : r.schedule[span - 1].version) << f.index;
    EXPECT_EQ(f.warming_up, span == 0);
  }
}

// never_block with a worker that falls behind: push never waits, late swaps are counted and
// postponed, the schedule records what served which frames, and the forced schedule
// reproduces the run exactly with the default (inline) launcher.
TEST(StreamingSchedule, LateSwapsNeverBlockAndTheScheduleReproducesTheRun) {
  const FrameMatrix y = gappy_stream(7);
  StreamingOptions options = schedule_options();
  options.never_block = true;
  // Fits queue up here and only run every 37 frames: every swap is late.
  std::deque<std::pair<Fit, std::shared_ptr<std::promise<std::optional<SubspaceModel>>>>> queue;
  auto slow = [&queue](Fit fit) {
    auto promise = std::make_shared<std::promise<std::optional<SubspaceModel>>>();
    std::future<std::optional<SubspaceModel>> future = promise->get_future();
    queue.emplace_back(std::move(fit), promise);
    return future;
  };
  auto worker = [&queue](Eigen::Index t) {
    if (t % 37 != 36) return;
    while (!queue.empty()) {
      queue.front().second->set_value(queue.front().first());
      queue.pop_front();
    }
  };
  const StreamRun late = run(y, options, slow, worker);
  EXPECT_GT(late.late, 3U);
  ASSERT_GE(late.schedule.size(), 3U);
  const StreamRun on_time = run(y, schedule_options());
  EXPECT_LT(late.schedule.size(), on_time.schedule.size()) << "late swaps refit less often";
  // A late model serves from after the worker delivered it (frames 37·j on).
  for (const ModelSpan& s : late.schedule) {
    EXPECT_GE(s.first_frame, (s.snapshot_frame / 37 + 1) * 37) << s.version;
  }

  StreamingOptions replay = schedule_options();
  replay.forced_schedule = late.schedule;
  const StreamRun reproduced = run(y, replay);
  EXPECT_EQ(reproduced.schedule.size(), late.schedule.size());
  for (std::size_t i = 0; i < late.schedule.size() && i < reproduced.schedule.size(); ++i) {
    EXPECT_EQ(reproduced.schedule[i].first_frame, late.schedule[i].first_frame);
    EXPECT_EQ(reproduced.schedule[i].snapshot_frame, late.schedule[i].snapshot_frame);
  }
  expect_identical(late.live, reproduced.live);
  expect_identical(late.smoothed, reproduced.smoothed);

  // fill_streaming with the same forced schedule gives the same smoothed topic.
  const FillResult filled = fill_streaming(y, replay);
  for (const StreamFrame& f : late.smoothed) {
    for (Eigen::Index i = 0; i < y.cols(); ++i) {
      const double a = filled.positions(f.index, i);
      const double b = f.positions(i);
      ASSERT_TRUE((std::isnan(a) && std::isnan(b)) || a == b);
    }
  }
}

// Warm-up frames are filled (relational) and smoothed frames flow at the input rate from the
// first lag frames on: no burst when the first model arrives.
TEST(StreamingSchedule, WarmupFramesAreFilledAndSmoothedFramesFlowWithoutBurst) {
  const FrameMatrix y = gappy_stream(9);
  const StreamingOptions options = schedule_options();
  StreamingFiller filler(y.cols(), options);
  std::vector<StreamFrame> smoothed;
  for (Eigen::Index t = 0; t < y.rows(); ++t) {
    const std::size_t before = smoothed.size();
    const StreamFrame live = filler.push(y.row(t).transpose(), smoothed);
    EXPECT_EQ(smoothed.size() - before, t < options.lag_frames ? 0U : 1U) << t;
    if (t >= 21 && t < 60) {  // marker 1 missing during the warm-up
      EXPECT_TRUE(live.warming_up);
      EXPECT_EQ(live.states[1], SampleState::filled) << t;
      EXPECT_NE(live.predictors[1] & predictor_relational, 0) << t;
      EXPECT_TRUE(std::isfinite(live.sd(1)));
    }
  }
  for (Eigen::Index t = 20; t < 60; ++t) {
    EXPECT_EQ(smoothed[static_cast<std::size_t>(t)].states[1], SampleState::filled) << t;
  }
}

}  // namespace
}  // namespace markerfill::engine
