#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <set>
#include <string>
#include <variant>
#include <vector>

#include "markerfill/formats/trial_io.hpp"
#include "replay_command.hpp"
#include "stream_test_support.hpp"

namespace markerfill::clients {
namespace {

// The command rejects a bad spec before connecting anywhere: exit 2 and one line on stderr.
TEST(StreamOcclusion, ReplayRejectsBadSpecWithExitTwo) {
  testing::TempDir dir;
  formats::Trial trial;
  trial.labels = {"A", "B"};
  trial.rate_hz = 100.0;
  trial.units = "mm";
  trial.positions = engine::FrameMatrix::Constant(10, 6, 1.0);
  const std::filesystem::path input = dir.file("tiny.csv");
  ASSERT_TRUE(formats::write_trial(input, trial).ok());
  for (const std::string spec : {"C:1:2", "A:5:6", "random:1:11", "A:1"}) {
    ReplayArgs args;
    args.input = input.string();
    args.endpoint = "tcp://127.0.0.1:1";  // never reached
    args.units = "mm";
    args.occlude = spec;
    int code = -1;
    const std::vector<std::string> lines =
        testing::stderr_lines_of([&] { code = run_replay_command(args); });
    EXPECT_EQ(code, 2) << spec;
    ASSERT_EQ(lines.size(), 1u) << spec;
    EXPECT_NE(lines[0].find("occlusion"), std::string::npos) << lines[0];
  }
}

TEST(StreamOcclusion, ReplayRejectsBadRateAndStreamWithExitTwo) {
  testing::TempDir dir;
  formats::Trial trial;
  trial.labels = {"A"};
  trial.units = "mm";
  trial.positions = engine::FrameMatrix::Constant(3, 3, 1.0);
  const std::filesystem::path input = dir.file("norate.csv");
  ASSERT_TRUE(formats::write_trial(input, trial).ok());
  struct Case {
    std::string rate;
    std::string stream;
  };
  // No rate in the file: realtime cannot pace and max has no nominal rate for the metadata.
  for (const Case& c : {Case{"realtime", ""}, Case{"max", ""}, Case{"fast", ""}, Case{"-5", ""},
                        Case{"0", ""}, Case{"100", "bad/name"}}) {
    ReplayArgs args;
    args.input = input.string();
    args.endpoint = "tcp://127.0.0.1:1";
    args.units = "mm";
    args.rate = c.rate;
    args.stream = c.stream;
    int code = -1;
    const std::vector<std::string> lines =
        testing::stderr_lines_of([&] { code = run_replay_command(args); });
    EXPECT_EQ(code, 2) << c.rate << " " << c.stream;
    EXPECT_EQ(lines.size(), 1u) << c.rate << " " << c.stream;
  }
}

}  // namespace
}  // namespace markerfill::clients
