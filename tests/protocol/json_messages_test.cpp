#include <gtest/gtest.h>

#include <string>

#include "markerfill/protocol/codec.hpp"
#include "test_support.hpp"

namespace markerfill::protocol {
namespace {

using test::raw_json_message;

TEST(MetadataCodec, RoundTripsRandomMessages) {
  std::vector<std::byte> bytes;
  for (std::uint64_t seed = 0; seed < 100; ++seed) {
    test::Rng rng(seed);
    const std::size_t markers = seed < 5 ? seed : seed * 3;
    const MetadataMessage message = test::random_metadata(rng, markers);
    ASSERT_TRUE(encode(message, bytes).ok()) << seed;
    const DecodeResult<MetadataMessage> decoded = decode_metadata(bytes);
    ASSERT_TRUE(decoded.ok()) << seed << " " << to_string(decoded.error());
    EXPECT_EQ(*decoded, message) << seed;
    const DecodeResult<Message> generic = decode(bytes);
    ASSERT_TRUE(generic.ok());
    EXPECT_EQ(std::get<MetadataMessage>(*generic), message);
  }
}

TEST(MetadataCodec, BodyIsTheDocumentedJson) {
  MetadataMessage message;
  message.stream = "walk";
  message.metadata_version = 1;
  message.marker_names = {"LASI", "RASI"};
  message.rate_hz = 100.0;
  message.source = "Vicon";
  message.model_state = ModelState::ready;
  message.model_version = 2;
  std::vector<std::byte> bytes;
  ASSERT_TRUE(encode(message, bytes).ok());
  const std::string body(reinterpret_cast<const char*>(bytes.data()) + 24, bytes.size() - 24);
  EXPECT_EQ(body, R"({"marker_names":["LASI","RASI"],"metadata_version":1,)"
                  R"("model":{"state":"ready","version":2},"rate_hz":100.0,"session_id":0,)"
                  R"("source":"Vicon","units":"mm"})");
}

TEST(MetadataCodec, AcceptsMinimalProducerMetadata) {
  const std::vector<std::byte> bytes = raw_json_message(
      MessageType::metadata, "cam.1",
      R"({"metadata_version":3,"marker_names":["a","b","c"],"units":"mm","rate_hz":120})");
  const DecodeResult<MetadataMessage> decoded = decode_metadata(bytes);
  ASSERT_TRUE(decoded.ok()) << to_string(decoded.error());
  EXPECT_EQ(decoded->stream, "cam.1");
  EXPECT_EQ(decoded->metadata_version, 3u);
  EXPECT_EQ(decoded->marker_names, (std::vector<std::string>{"a", "b", "c"}));
  EXPECT_EQ(decoded->rate_hz, 120.0);
  EXPECT_EQ(decoded->session_id, 0u);
  EXPECT_EQ(decoded->source, "");
  EXPECT_EQ(decoded->model_state, ModelState::none);
  EXPECT_EQ(decoded->model_version, 0u);
}

TEST(MetadataCodec, IgnoresUnknownKeys) {
  const std::vector<std::byte> bytes =
      raw_json_message(MessageType::metadata, "s",
                       R"({"metadata_version":0,"marker_names":[],"units":"mm","rate_hz":50.5,)"
                       R"("future":{"x":[1,2]},"model":{"state":"training","later":true}})");
  const DecodeResult<MetadataMessage> decoded = decode_metadata(bytes);
  ASSERT_TRUE(decoded.ok()) << to_string(decoded.error());
  EXPECT_EQ(decoded->model_state, ModelState::training);
  EXPECT_EQ(decoded->rate_hz, 50.5);
}

TEST(MetadataCodec, RejectsInvalidFieldsAsBadField) {
  const char* const bodies[] = {
      R"({"marker_names":["a"],"units":"mm","rate_hz":100})",                      // no version
      R"({"metadata_version":1,"units":"mm","rate_hz":100})",                      // no names
      R"({"metadata_version":1,"marker_names":["a"],"rate_hz":100})",              // no units
      R"({"metadata_version":1,"marker_names":["a"],"units":"mm"})",               // no rate
      R"({"metadata_version":1,"marker_names":["a"],"units":"m","rate_hz":100})",  // not mm
      R"({"metadata_version":1,"marker_names":["a"],"units":"mm","rate_hz":0})",   // rate 0
      R"({"metadata_version":1,"marker_names":["a"],"units":"mm","rate_hz":-100})",
      R"({"metadata_version":1,"marker_names":["a"],"units":"mm","rate_hz":"100"})",
      R"({"metadata_version":-1,"marker_names":["a"],"units":"mm","rate_hz":100})",
      R"({"metadata_version":1.0,"marker_names":["a"],"units":"mm","rate_hz":100})",
      R"({"metadata_version":4294967296,"marker_names":["a"],"units":"mm","rate_hz":100})",
      R"({"metadata_version":1,"marker_names":"a","units":"mm","rate_hz":100})",
      R"({"metadata_version":1,"marker_names":["a","a"],"units":"mm","rate_hz":100})",    // dup
      R"({"metadata_version":1,"marker_names":[""],"units":"mm","rate_hz":100})",         // empty
      R"({"metadata_version":1,"marker_names":["a\u0001"],"units":"mm","rate_hz":100})",  // control
      R"({"metadata_version":1,"marker_names":[1],"units":"mm","rate_hz":100})",
      R"({"metadata_version":1,"marker_names":["a"],"units":"mm","rate_hz":100,"source":7})",
      R"({"metadata_version":1,"marker_names":["a"],"units":"mm","rate_hz":100,"session_id":-2})",
      R"({"metadata_version":1,"marker_names":["a"],"units":"mm","rate_hz":100,"model":[]})",
      R"({"metadata_version":1,"marker_names":["a"],"units":"mm","rate_hz":100,)"
      R"("model":{"state":"great"}})",
      R"({"metadata_version":1,"marker_names":["a"],"units":"mm","rate_hz":100,)"
      R"("model":{"version":-1}})",
  };
  for (const char* body : bodies) {
    const std::vector<std::byte> bytes = raw_json_message(MessageType::metadata, "s", body);
    const DecodeResult<MetadataMessage> decoded = decode_metadata(bytes);
    ASSERT_FALSE(decoded.ok()) << body;
    EXPECT_EQ(decoded.error(), DecodeError::bad_field) << body;
  }
  const std::string long_name(256, 'n');
  const std::string body = R"({"metadata_version":1,"marker_names":[")" + long_name +
                           R"("],"units":"mm","rate_hz":100})";
  EXPECT_EQ(decode_metadata(raw_json_message(MessageType::metadata, "s", body)).error(),
            DecodeError::bad_field);
}

TEST(MetadataCodec, EncoderRejectsInvalidFields) {
  std::vector<std::byte> bytes;
  MetadataMessage message;
  message.stream = "s";
  message.rate_hz = 100.0;
  message.marker_names = {"a", "b"};
  ASSERT_TRUE(encode(message, bytes).ok());
  const auto expect_bad = [&](MetadataMessage m, EncodeError expected) {
    EXPECT_EQ(encode(m, bytes), EncodeStatus(expected));
  };
  MetadataMessage m = message;
  m.marker_names = {"a", "a"};
  expect_bad(m, EncodeError::bad_field);
  m = message;
  m.marker_names = {"bad\xFFutf8"};
  expect_bad(m, EncodeError::bad_field);
  m = message;
  m.marker_names = {"tab\there"};
  expect_bad(m, EncodeError::bad_field);
  m = message;
  m.source = "\xC0\xAF";  // overlong '/'
  expect_bad(m, EncodeError::bad_field);
  m = message;
  m.rate_hz = std::numeric_limits<double>::quiet_NaN();
  expect_bad(m, EncodeError::bad_field);
  m = message;
  m.rate_hz = 0.0;
  expect_bad(m, EncodeError::bad_field);
  m = message;
  m.model_state = static_cast<ModelState>(9);
  expect_bad(m, EncodeError::bad_field);
  m = message;
  m.stream = "";
  expect_bad(m, EncodeError::bad_name);
  m = message;
  m.marker_names.assign(20000, "");
  for (std::size_t i = 0; i < m.marker_names.size(); ++i) {
    m.marker_names[i] = std::string(60, 'x') + std::to_string(i);
  }
  expect_bad(m, EncodeError::too_large);  // > 1 MiB of JSON
}

TEST(EndOfStreamCodec, RoundTripsRandomMessages) {
  std::vector<std::byte> bytes;
  for (std::uint64_t seed = 0; seed < 100; ++seed) {
    test::Rng rng(seed);
    const EndOfStreamMessage message = test::random_end_of_stream(rng);
    ASSERT_TRUE(encode(message, bytes).ok());
    EXPECT_EQ(bytes.size(), body_offset_for(message.stream.size()) + 24);
    const DecodeResult<EndOfStreamMessage> decoded = decode_end_of_stream(bytes);
    ASSERT_TRUE(decoded.ok()) << to_string(decoded.error());
    EXPECT_EQ(*decoded, message);
  }
}

TEST(EndOfStreamCodec, BodyLengthMustBeExact) {
  std::vector<std::byte> body(24, std::byte{1});
  EXPECT_TRUE(decode_end_of_stream(test::raw_message(3, 0, "s", body)).ok());
  body.push_back(std::byte{0});
  EXPECT_EQ(decode_end_of_stream(test::raw_message(3, 0, "s", body)).error(),
            DecodeError::bad_length);
  body.resize(23);
  EXPECT_EQ(decode_end_of_stream(test::raw_message(3, 0, "s", body)).error(),
            DecodeError::too_short);
  EXPECT_EQ(decode_end_of_stream(test::raw_message(3, 0, "", std::vector<std::byte>(24))).error(),
            DecodeError::bad_name);
}

TEST(StatusCodec, RoundTripsRandomMessages) {
  std::vector<std::byte> bytes;
  for (std::uint64_t seed = 0; seed < 100; ++seed) {
    test::Rng rng(seed);
    const StatusMessage message = test::random_status(rng, seed % 3 == 0);
    ASSERT_TRUE(encode(message, bytes).ok()) << seed;
    const DecodeResult<StatusMessage> decoded = decode_status(bytes);
    ASSERT_TRUE(decoded.ok()) << seed << " " << to_string(decoded.error());
    EXPECT_EQ(*decoded, message) << seed << "\n" << message.details.dump();
  }
}

TEST(StatusCodec, ValidatesFields) {
  EXPECT_TRUE(decode_status(raw_json_message(MessageType::status, "", R"({"time_ns":-5})")).ok());
  const DecodeResult<StatusMessage> minimal = decode_status(
      raw_json_message(MessageType::status, "x", R"({"time_ns":9223372036854775807})"));
  ASSERT_TRUE(minimal.ok());
  EXPECT_EQ(minimal->time_ns, std::numeric_limits<std::int64_t>::max());
  EXPECT_TRUE(minimal->details.is_object() && minimal->details.empty());
  for (const char* body :
       {R"({})", R"({"time_ns":"1"})", R"({"time_ns":1.5})", R"({"time_ns":9223372036854775808})",
        R"({"time_ns":1,"details":[]})", R"({"time_ns":1,"message":null})",
        R"({"time_ns":1,"session_id":1e3})"}) {
    EXPECT_EQ(decode_status(raw_json_message(MessageType::status, "x", body)).error(),
              DecodeError::bad_field)
        << body;
  }
  StatusMessage message;
  message.details = nlohmann::json::array();
  std::vector<std::byte> bytes;
  EXPECT_EQ(encode(message, bytes), EncodeStatus(EncodeError::bad_field));
  message.details = {{"name", "\xFF"}};
  EXPECT_EQ(encode(message, bytes), EncodeStatus(EncodeError::bad_field));
}

TEST(ControlCodec, RoundTripsRandomMessages) {
  std::vector<std::byte> bytes;
  for (std::uint64_t seed = 0; seed < 100; ++seed) {
    test::Rng rng(seed);
    const ControlMessage message = test::random_control(rng, seed % 4 == 0);
    ASSERT_TRUE(encode(message, bytes).ok()) << seed;
    const DecodeResult<ControlMessage> decoded = decode_control(bytes);
    ASSERT_TRUE(decoded.ok()) << seed << " " << to_string(decoded.error());
    EXPECT_EQ(*decoded, message) << seed;
  }
}

TEST(ControlCodec, DecodesTheIssueExampleAndRejectsUnknownRequests) {
  const DecodeResult<ControlMessage> decoded =
      decode_control(raw_json_message(MessageType::control, "x", R"({"request":"metadata"})"));
  ASSERT_TRUE(decoded.ok()) << to_string(decoded.error());
  EXPECT_EQ(decoded->stream, "x");
  EXPECT_EQ(decoded->request, ControlRequest::metadata);
  EXPECT_TRUE(decoded->args.is_object() && decoded->args.empty());
  for (const char* body : {R"({})", R"({"request":"reboot"})", R"({"request":1})",
                           R"({"request":"status","args":5})"}) {
    EXPECT_EQ(decode_control(raw_json_message(MessageType::control, "x", body)).error(),
              DecodeError::bad_field)
        << body;
  }
}

TEST(JsonBodies, MalformedJsonIsBadJson) {
  const std::string deep_ok = std::string(63, '[') + std::string(63, ']');
  const std::string too_deep = std::string(65, '[') + std::string(65, ']');
  const std::string brackets_in_string =
      R"({"time_ns":1,"message":")" + std::string(500, '[') + "\"}";
  ASSERT_TRUE(decode_status(raw_json_message(MessageType::status, "", brackets_in_string)).ok());
  const std::string bodies[] = {
      "",
      " ",
      "{",
      "[]",
      "null",
      "42",
      R"("string")",
      R"({"time_ns":})",
      R"({"time_ns":1}garbage)",
      R"({"time_ns":1,})",
      "{\"time_ns\":1,\"message\":\"\xFF\"}",     // invalid UTF-8
      "{\"time_ns\":1,\"message\":\"\\ud800\"}",  // lone surrogate escape
      "{\"time_ns\":1} // comment",
      R"({"time_ns":1,"details":{"a":)" + too_deep + "}}",
      std::string(100000, '[') + std::string(100000, ']'),
      std::string(100000, '{'),
      std::string("{\"time_ns\":1\0}", 14),
      R"({"time_ns":1,"details":{"x":NaN}})",
      R"({"time_ns":1,"details":{"x":1e400}})",  // overflows binary64
  };
  for (const std::string& body : bodies) {
    EXPECT_EQ(decode_status(raw_json_message(MessageType::status, "", body)).error(),
              DecodeError::bad_json)
        << body.substr(0, 80);
  }
  const std::string nested = R"({"time_ns":1,"details":{"a":)" + deep_ok.substr(2, 122) + "}}";
  EXPECT_TRUE(decode_status(raw_json_message(MessageType::status, "", nested)).ok()) << nested;
}

TEST(JsonBodies, ToleratesAByteOrderMarkAndWhitespace) {
  const DecodeResult<StatusMessage> decoded = decode_status(
      raw_json_message(MessageType::status, "", "\xEF\xBB\xBF {\"time_ns\" : 3 }\r\n"));
  ASSERT_TRUE(decoded.ok()) << to_string(decoded.error());
  EXPECT_EQ(decoded->time_ns, 3);
}

TEST(JsonBodies, CapIsConfigurable) {
  const std::string body = R"({"time_ns":1,"message":")" + std::string(2000, 'm') + "\"}";
  const std::vector<std::byte> bytes = raw_json_message(MessageType::status, "x", body);
  DecodeOptions options;
  options.max_json_body_bytes = body.size();
  EXPECT_TRUE(decode_status(bytes, options).ok());
  options.max_json_body_bytes = body.size() - 1;
  EXPECT_EQ(decode_status(bytes, options).error(), DecodeError::too_large);
}

TEST(JsonBodies, JsonTypesRejectFrameFlags) {
  std::vector<std::byte> bytes = raw_json_message(MessageType::status, "x", R"({"time_ns":1})");
  ASSERT_TRUE(decode_status(bytes).ok());
  for (int bit = 0; bit < 8; ++bit) {
    bytes[7] = static_cast<std::byte>(1 << bit);
    EXPECT_EQ(decode_status(bytes).error(), DecodeError::bad_flags) << bit;
  }
}

TEST(JsonBodies, EmptyStreamOnlyForStatusAndControl) {
  EXPECT_TRUE(
      decode_control(raw_json_message(MessageType::control, "", R"({"request":"status"})")).ok());
  EXPECT_EQ(
      decode_metadata(
          raw_json_message(MessageType::metadata, "",
                           R"({"metadata_version":1,"marker_names":[],"units":"mm","rate_hz":1})"))
          .error(),
      DecodeError::bad_name);
}

}  // namespace
}  // namespace markerfill::protocol
