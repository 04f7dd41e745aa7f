#include "markerfill/server/config.hpp"

#include <gtest/gtest.h>

#include <vector>

namespace markerfill::server {
namespace {

CommandLine parse(std::vector<const char*> args) {
  args.insert(args.begin(), "markerfilld");
  return parse_command_line(static_cast<int>(args.size()), args.data());
}

TEST(ServerConfig, DefaultsAreValid) {
  EXPECT_TRUE(validate(Config{}));
  const CommandLine line = parse({});
  EXPECT_FALSE(line.exit_code) << line.message;
}

TEST(ServerConfig, OutputHighWaterMarkHoldsTheWarmupBurstAtTheMaximumRate) {
  Config config;
  // 2 topics × (2 s warm-up + 0.25 s lag + 1 s) at 2 000 Hz = 2 × 6 500 messages.
  EXPECT_EQ(output_hwm_messages(config), 13000);
  config.max_rate_hz = 240.0;
  EXPECT_EQ(output_hwm_messages(config), 2 * (480 + 60 + 240));
  config.warmup_frames = 1000;
  EXPECT_EQ(output_hwm_messages(config), 2 * (1000 + 60 + 240));
  config.output_hwm = 0;
  EXPECT_EQ(output_hwm_messages(config), 0);
  config.output_hwm = 77;
  EXPECT_EQ(output_hwm_messages(config), 77);
  Config from_json;
  ASSERT_TRUE(apply_json(nlohmann::json{{"output_hwm", 5}}, from_json));
  ASSERT_TRUE(apply_json(nlohmann::json{{"output_hwm", nullptr}}, from_json));
  EXPECT_FALSE(from_json.output_hwm.has_value());
}

TEST(ServerConfig, FlagsOverrideDefaults) {
  const CommandLine line = parse(
      {"--input", "tcp://127.0.0.1:7000", "--output", "tcp://127.0.0.1:7001", "--lag", "12",
       "--warmup", "90", "--idle-timeout-ms", "250", "--output-hwm", "5", "--log-level", "debug",
       "--no-refit", "--max-message-bytes", "1000", "--max-stream-opens-per-s", "2.5"});
  ASSERT_FALSE(line.exit_code) << line.message;
  EXPECT_EQ(line.config.input_endpoint, "tcp://127.0.0.1:7000");
  EXPECT_EQ(line.config.output_endpoint, "tcp://127.0.0.1:7001");
  EXPECT_EQ(line.config.lag_frames, 12);
  EXPECT_EQ(line.config.warmup_frames, 90);
  EXPECT_EQ(line.config.idle_timeout_ms, 250);
  EXPECT_EQ(line.config.output_hwm, 5);
  EXPECT_EQ(line.config.log_level, "debug");
  EXPECT_FALSE(line.config.refit);
  EXPECT_EQ(line.config.max_message_bytes, 1000U);
  EXPECT_DOUBLE_EQ(line.config.max_stream_opens_per_s, 2.5);
}

TEST(ServerConfig, JsonKeysApplyAndUnknownOnesFail) {
  Config config;
  const nlohmann::json json = {{"lag_frames", 20},
                               {"warmup_frames", nullptr},
                               {"model", {{"tol", 0.01}, {"rank", 8}}},
                               {"output_hwm", 3},
                               {"max_stream_opens_per_s", 0}};
  ASSERT_TRUE(apply_json(json, config));
  EXPECT_EQ(config.max_stream_opens_per_s, 0.0);
  EXPECT_EQ(config.lag_frames, 20);
  EXPECT_FALSE(config.warmup_frames);
  EXPECT_EQ(config.model.rank, 8);
  EXPECT_DOUBLE_EQ(config.model.tol, 0.01);
  EXPECT_FALSE(apply_json({{"lag_frame", 1}}, config));
  EXPECT_FALSE(apply_json({{"lag_frames", "ten"}}, config));
  EXPECT_FALSE(apply_json({{"lag_frames", 2.5}}, config));
  EXPECT_FALSE(apply_json({{"model", {{"bogus", 1}}}}, config));
  EXPECT_FALSE(apply_json(nlohmann::json::array(), config));
}

TEST(ServerConfig, InvalidValuesAreRejectedWithExitCode2) {
  for (std::vector<const char*> args : std::vector<std::vector<const char*>>{
           {"--lag", "-1"},
           {"--warmup", "0"},
           {"--idle-timeout-ms", "0"},
           {"--log-level", "loud"},
           {"--input", "tcp://127.0.0.1:7000", "--output", "tcp://127.0.0.1:7000"},
           {"--max-message-bytes", "10"},
           {"--output-hwm", "-3"},
           {"--max-stream-opens-per-s", "-1"},
           {"--lag", "x"},
           {"--no-such-flag"},
           {"--config", "/nonexistent/markerfilld.json"}}) {
    const CommandLine line = parse(args);
    ASSERT_TRUE(line.exit_code) << args[0];
    EXPECT_EQ(*line.exit_code, 2) << args[0];
    EXPECT_EQ(line.message.find('\n'), std::string::npos) << line.message;
  }
}

TEST(ServerConfig, StreamOptionsFollowTheRateUnlessOverridden) {
  Config config;
  const engine::StreamingOptions at_100 = stream_options(config, 100.0);
  const engine::StreamingOptions defaults = engine::streaming_defaults(100.0, 0.25);
  EXPECT_EQ(at_100.lag_frames, defaults.lag_frames);
  EXPECT_EQ(at_100.warmup_frames, 200);
  EXPECT_EQ(at_100.refit_interval_frames, defaults.refit_interval_frames);
  config.lag_frames = 3;
  config.warmup_frames = 40;
  config.refit = false;
  const engine::StreamingOptions fixed = stream_options(config, 100.0);
  EXPECT_EQ(fixed.lag_frames, 3);
  EXPECT_EQ(fixed.warmup_frames, 40);
  EXPECT_EQ(fixed.refit_interval_frames, 0);
}

}  // namespace
}  // namespace markerfill::server
