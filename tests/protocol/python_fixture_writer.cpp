// Writes C++-encoded messages and their expected decodings for the Python client's unit test
// (clients/python/test_markerfill_client.py). Usage: protocol_python_fixture_writer DIR

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>

#include "markerfill/protocol/codec.hpp"
#include "markerfill/protocol/topic.hpp"
#include "test_support.hpp"

namespace mp = markerfill::protocol;

namespace {

nlohmann::json frame_fields(const mp::FrameMessage& frame) {
  nlohmann::json positions_bits = nlohmann::json::array();
  for (double v : frame.positions_mm) positions_bits.push_back(std::bit_cast<std::uint64_t>(v));
  nlohmann::json sd_bits = nlohmann::json::array();
  for (float v : frame.sd_mm) sd_bits.push_back(std::bit_cast<std::uint32_t>(v));
  nlohmann::json states = nlohmann::json::array();
  for (mp::MarkerState s : frame.states) states.push_back(static_cast<int>(s));
  nlohmann::json predictors = nlohmann::json::array();
  for (std::size_t k = 0; k < frame.marker_count(); ++k) predictors.push_back(frame.predictor(k));
  return {{"stream", frame.stream},
          {"smoothed", frame.smoothed},
          {"session_id", frame.session_id},
          {"sequence", frame.sequence},
          {"source_frame", frame.source_frame},
          {"capture_time_ns", frame.capture_time_ns},
          {"receive_time_ns", frame.receive_time_ns},
          {"publish_time_ns", frame.publish_time_ns},
          {"metadata_version", frame.metadata_version},
          {"marker_count", frame.marker_count()},
          {"has_sd", frame.has_sd()},
          {"positions_bits", positions_bits},
          {"states", states},
          {"predictors", predictors},
          {"sd_bits", sd_bits}};
}

nlohmann::json expected_fields(const mp::Message& message) {
  struct Visitor {
    nlohmann::json operator()(const mp::FrameMessage& m) const { return frame_fields(m); }
    nlohmann::json operator()(const mp::MetadataMessage& m) const {
      return {{"stream", m.stream},
              {"session_id", m.session_id},
              {"metadata_version", m.metadata_version},
              {"marker_names", m.marker_names},
              {"units", mp::wire_length_unit},
              {"rate_hz", m.rate_hz},
              {"source", m.source},
              {"model_state", mp::to_string(m.model_state)},
              {"model_version", m.model_version}};
    }
    nlohmann::json operator()(const mp::EndOfStreamMessage& m) const {
      return {{"stream", m.stream},
              {"session_id", m.session_id},
              {"frame_count", m.frame_count},
              {"last_source_frame", m.last_source_frame}};
    }
    nlohmann::json operator()(const mp::StatusMessage& m) const {
      return {{"stream", m.stream},
              {"session_id", m.session_id},
              {"time_ns", m.time_ns},
              {"message", m.message},
              {"details", m.details}};
    }
    nlohmann::json operator()(const mp::ControlMessage& m) const {
      return {{"stream", m.stream}, {"request", mp::to_string(m.request)}, {"args", m.args}};
    }
  };
  return std::visit(Visitor{}, message);
}

class FixtureWriter {
 public:
  explicit FixtureWriter(std::filesystem::path dir) : dir_(std::move(dir)) {}

  bool add_valid(const std::string& name, const mp::Message& message) {
    const std::vector<std::byte> bytes = mp::test::encode_or_die(message);
    const mp::DecodeResult<mp::MessageHeader> header = mp::peek_header(bytes);
    if (!header) return false;
    const std::string topic = mp::publish_topic(*header);
    cases_.push_back({{"file", name + ".bin"},
                      {"type", mp::to_string(mp::message_type(message))},
                      {"topic", topic.empty() ? nlohmann::json(nullptr) : nlohmann::json(topic)},
                      {"fields", expected_fields(message)}});
    return write(name, bytes);
  }

  // The C++ decoder's verdict is recorded, so the Python decoder is held to the same one.
  bool add_invalid(const std::string& name, const std::vector<std::byte>& bytes) {
    const mp::DecodeResult<mp::Message> decoded = mp::decode(bytes);
    if (decoded.ok()) return false;
    cases_.push_back({{"file", name + ".bin"}, {"error", mp::to_string(decoded.error())}});
    return write(name, bytes);
  }

  bool finish() {
    std::ofstream out(dir_ / "expected.json");
    out << nlohmann::json{{"cases", cases_}}.dump(1) << "\n";
    return static_cast<bool>(out);
  }

 private:
  bool write(const std::string& name, const std::vector<std::byte>& bytes) {
    std::ofstream out(dir_ / (name + ".bin"), std::ios::binary);
    out.write(reinterpret_cast<const char*>(bytes.data()),
              static_cast<std::streamsize>(bytes.size()));
    return static_cast<bool>(out);
  }

  std::filesystem::path dir_;
  nlohmann::json cases_ = nlohmann::json::array();
};

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: " << argv[0] << " OUTPUT_DIR\n";
    return 2;
  }
  const std::filesystem::path dir(argv[1]);
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) {
    std::cerr << "cannot create " << dir << ": " << ec.message() << "\n";
    return 1;
  }
  FixtureWriter writer(dir);
  mp::test::Rng rng(20240601);
  bool ok = writer.add_valid("example_frame", mp::test::example_frame());
  int index = 0;
  for (std::size_t markers : {0, 1, 17, 300}) {
    for (bool sd : {false, true}) {
      ok = ok && writer.add_valid("frame_" + std::to_string(index++),
                                  mp::test::random_frame(rng, markers, sd));
    }
  }
  ok = ok && writer.add_valid("metadata_0", mp::test::random_metadata(rng, 0));
  ok = ok && writer.add_valid("metadata_1", mp::test::random_metadata(rng, 12));
  ok = ok && writer.add_valid("eos", mp::test::random_end_of_stream(rng));
  ok = ok && writer.add_valid("status_stream", mp::test::random_status(rng, false));
  ok = ok && writer.add_valid("status_daemon", mp::test::random_status(rng, true));
  ok = ok && writer.add_valid("control", mp::test::random_control(rng, false));

  const std::vector<std::byte> example = mp::test::encode_or_die(mp::test::example_frame());
  std::vector<std::byte> bytes(example.begin(), example.begin() + 5);
  ok = ok && writer.add_invalid("bad_too_short", bytes);
  bytes.assign(example.begin(), example.end() - 1);
  ok = ok && writer.add_invalid("bad_truncated", bytes);
  bytes = example;
  bytes[0] = std::byte{'X'};
  ok = ok && writer.add_invalid("bad_magic", bytes);
  bytes = example;
  bytes[4] = std::byte{1};  // version 1 frames had no predictor bytes
  ok = ok && writer.add_invalid("bad_version", bytes);
  bytes = example;
  bytes[6] = std::byte{9};
  ok = ok && writer.add_invalid("bad_type", bytes);
  bytes = example;
  bytes[7] = std::byte{0x80};
  ok = ok && writer.add_invalid("bad_flags", bytes);
  bytes = example;
  mp::test::patch_u32(bytes, 24 + 52, 4);
  ok = ok && writer.add_invalid("bad_marker_count", bytes);
  bytes = example;
  bytes[153] = std::byte{8};
  ok = ok && writer.add_invalid("bad_state", bytes);
  bytes = example;
  bytes[156] = std::byte{0x20};
  ok = ok && writer.add_invalid("bad_predictor", bytes);
  bytes = example;
  bytes[158] = std::byte{1};
  ok = ok && writer.add_invalid("bad_padding", bytes);
  bytes = example;
  bytes[14] = std::byte{'/'};
  ok = ok && writer.add_invalid("bad_name", bytes);
  ok = ok && writer.add_invalid("bad_json", mp::test::raw_json_message(mp::MessageType::status, "",
                                                                       "{\"time_ns\":"));
  ok = ok &&
       writer.add_invalid(
           "bad_field",
           mp::test::raw_json_message(
               mp::MessageType::metadata, "s",
               R"({"metadata_version":1,"marker_names":["a","a"],"units":"mm","rate_hz":100})"));
  ok = ok && writer.add_invalid(
                 "bad_units",
                 mp::test::raw_json_message(
                     mp::MessageType::metadata, "s",
                     R"({"metadata_version":1,"marker_names":["a"],"units":"m","rate_hz":100})"));
  ok = ok && writer.finish();
  if (!ok) {
    std::cerr << "failed to write fixtures to " << dir << "\n";
    return 1;
  }
  return 0;
}
