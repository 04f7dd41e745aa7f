// ViewRunTracker: which run of a stream a message belongs to, with late frames of an ended run.
#include "view_runs.hpp"

#include <gtest/gtest.h>

namespace markerfill::clients {
namespace {

TEST(ViewRuns, LateFrameOfAnEndedRunKeepsItsRun) {
  ViewRunTracker runs;
  EXPECT_EQ(runs.observe("walk", 9, 1), 0u);  // Metadata
  EXPECT_EQ(runs.observe("walk", 9, 2), 0u);  // frames under a refitted model
  EXPECT_EQ(runs.end("walk"), 0u);
  // The viewer's pending last frame goes out after the end of stream.
  EXPECT_EQ(runs.observe("walk", 9, 2), 0u);
  EXPECT_EQ(runs.observe("walk", 9, 1), 0u);
  EXPECT_EQ(runs.current("walk"), 0u);
}

TEST(ViewRuns, NewVersionOrSessionAfterTheEndStartsTheNextRun) {
  ViewRunTracker runs;
  runs.observe("walk", 9, 2);
  EXPECT_EQ(runs.end("walk"), 0u);
  EXPECT_EQ(runs.observe("walk", 9, 3), 1u);  // the next producer's Metadata, new epoch
  EXPECT_EQ(runs.observe("walk", 9, 3), 1u);
  EXPECT_EQ(runs.current("walk"), 1u);
  EXPECT_EQ(runs.end("walk"), 1u);
  // A restarted daemon: another session, versions start low again.
  EXPECT_EQ(runs.observe("walk", 10, 1), 2u);
  EXPECT_EQ(runs.observe("walk", 10, 2), 2u);
}

TEST(ViewRuns, WithoutAnEndTheRunContinues) {
  ViewRunTracker runs;
  runs.observe("walk", 9, 5);
  EXPECT_EQ(runs.observe("walk", 9, 6), 0u);
  EXPECT_EQ(runs.observe("walk", 10, 1), 0u);  // daemon restarted without an end of stream
  EXPECT_EQ(runs.current("walk"), 0u);
}

TEST(ViewRuns, StreamsAreCountedApart) {
  ViewRunTracker runs;
  runs.observe("a", 1, 1);
  runs.observe("b", 1, 1);
  runs.end("a");
  EXPECT_EQ(runs.observe("a", 1, 2), 1u);
  EXPECT_EQ(runs.observe("b", 1, 2), 0u);
  EXPECT_EQ(runs.current("unknown"), 0u);
}

}  // namespace
}  // namespace markerfill::clients
