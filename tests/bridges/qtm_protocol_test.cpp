// Golden tests of the Qualisys RT codec against byte layouts written out by hand from the
// protocol's description (little endian: size including the 8-byte header, type; data packets:
// int64 timestamp, uint32 frame, uint32 component count, then per component uint32 size,
// uint32 type, uint32 marker count, uint16 2D drop rate, uint16 2D out-of-sync rate, markers).
#include "markerfill/bridges/qtm_protocol.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>
#include <string>
#include <vector>

namespace markerfill::bridges::qtm {
namespace {

std::vector<std::byte> bytes(std::initializer_list<int> values) {
  std::vector<std::byte> out;
  for (int v : values) out.push_back(static_cast<std::byte>(v));
  return out;
}

void append_u32(std::vector<std::byte>& out, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::byte>((v >> (8 * i)) & 0xFF));
}
void append_u16(std::vector<std::byte>& out, std::uint16_t v) {
  out.push_back(static_cast<std::byte>(v & 0xFF));
  out.push_back(static_cast<std::byte>(v >> 8));
}
void append_f32(std::vector<std::byte>& out, float f) {
  std::uint32_t v;
  std::memcpy(&v, &f, 4);
  append_u32(out, v);
}

TEST(QtmProtocol, CommandPacketIsSizeTypeTextAndNul) {
  std::vector<std::byte> out;
  encode_text_packet(PacketType::command, "Version set to 1.25", out);
  std::vector<std::byte> expected = bytes({28, 0, 0, 0, 1, 0, 0, 0});
  for (char c : std::string("Version set to 1.25")) expected.push_back(static_cast<std::byte>(c));
  expected.push_back(std::byte{0});
  EXPECT_EQ(out, expected);
}

TEST(QtmProtocol, EventAndNoMoreDataPackets) {
  std::vector<std::byte> out;
  encode_event(Event::capture_started, out);
  EXPECT_EQ(out, bytes({9, 0, 0, 0, 6, 0, 0, 0, 3}));
  encode_event(Event::qtm_shutting_down, out);
  EXPECT_EQ(out, bytes({9, 0, 0, 0, 6, 0, 0, 0, 12}));
  encode_no_more_data(out);
  EXPECT_EQ(out, bytes({8, 0, 0, 0, 4, 0, 0, 0}));
}

TEST(QtmProtocol, DataPacketWith3D3DResAnd3DNoLabels) {
  const std::vector<float> xyz = {1.5F, -2.0F, 3.25F, NAN, NAN, NAN};
  const std::vector<float> residual = {0.125F, NAN};
  DataFrame frame;
  frame.timestamp_us = 0x0102030405060708ULL;
  frame.frame_number = 4242;
  frame.xyz_mm = xyz;
  frame.residual_mm = residual;
  std::vector<std::byte> out;
  encode_data(frame, component_3d | component_3d_residual | component_3d_no_labels, out);

  std::vector<std::byte> expected;
  const std::uint32_t c3d = 16 + 2 * 12;
  const std::uint32_t cres = 16 + 2 * 16;
  const std::uint32_t cnol = 16 + 2 * 16;
  append_u32(expected, 8 + 16 + c3d + cres + cnol);
  append_u32(expected, 3);  // data
  append_u32(expected, 0x05060708);
  append_u32(expected, 0x01020304);
  append_u32(expected, 4242);
  append_u32(expected, 3);
  append_u32(expected, c3d);
  append_u32(expected, 1);  // 3D
  append_u32(expected, 2);
  append_u16(expected, 0);
  append_u16(expected, 0);
  for (float f : xyz) append_f32(expected, f);
  append_u32(expected, cres);
  append_u32(expected, 9);  // 3D with residuals
  append_u32(expected, 2);
  append_u16(expected, 0);
  append_u16(expected, 0);
  for (int k = 0; k < 2; ++k) {
    for (int a = 0; a < 3; ++a) append_f32(expected, xyz[static_cast<std::size_t>(3 * k + a)]);
    append_f32(expected, residual[static_cast<std::size_t>(k)]);
  }
  append_u32(expected, cnol);
  append_u32(expected, 2);  // 3D without labels
  append_u32(expected, 2);
  append_u16(expected, 0);
  append_u16(expected, 0);
  for (int k = 0; k < 2; ++k) {
    for (int a = 0; a < 3; ++a) append_f32(expected, xyz[static_cast<std::size_t>(3 * k + a)]);
    append_u32(expected, static_cast<std::uint32_t>(k + 1));
  }
  EXPECT_EQ(out, expected);

  // The hand-built bytes decode (as bridge qtm reads QTM) to the same frame.
  const auto packet = next_packet(expected, 1U << 20);
  ASSERT_TRUE(packet && packet->has_value());
  const Result<DecodedFrame> decoded = decode_data(**packet);
  ASSERT_TRUE(decoded);
  EXPECT_EQ(decoded->timestamp_us, 0x0102030405060708ULL);
  EXPECT_EQ(decoded->frame_number, 4242u);
  EXPECT_TRUE(decoded->has_3d);
  EXPECT_TRUE(decoded->has_residual);
  ASSERT_EQ(decoded->xyz_mm.size(), 6u);
  EXPECT_EQ(decoded->xyz_mm[0], 1.5F);
  EXPECT_EQ(decoded->xyz_mm[2], 3.25F);
  EXPECT_TRUE(std::isnan(decoded->xyz_mm[3]));
  EXPECT_EQ(decoded->residual_mm[0], 0.125F);
  // A component whose marker count runs past its size is refused.
  std::vector<std::byte> bad = expected;
  bad[24 + 8] = std::byte{3};  // the 3D component claims 3 markers in room for 2
  EXPECT_FALSE(decode_data(**next_packet(bad, 1U << 20)));
}

TEST(QtmProtocol, DecodesEventPackets) {
  const std::vector<std::byte> wire = bytes({9, 0, 0, 0, 6, 0, 0, 0, 3});
  const auto started = next_packet(wire, 64);
  ASSERT_TRUE(started && started->has_value());
  const Result<Event> event = decode_event(**started);
  ASSERT_TRUE(event);
  EXPECT_EQ(*event, Event::capture_started);
  EXPECT_FALSE(decode_event(**next_packet(bytes({9, 0, 0, 0, 6, 0, 0, 0, 0}), 64)));
  EXPECT_FALSE(decode_event(**next_packet(bytes({10, 0, 0, 0, 6, 0, 0, 0, 3, 3}), 64)));
  EXPECT_FALSE(decode_event(**next_packet(bytes({9, 0, 0, 0, 1, 0, 0, 0, 3}), 64)));
}

TEST(QtmProtocol, NextPacketWaitsForWholePacketsAndRejectsBadSizes) {
  std::vector<std::byte> stream;
  std::vector<std::byte> one;
  encode_text_packet(PacketType::command, "GetState", one);
  stream.insert(stream.end(), one.begin(), one.end());
  stream.insert(stream.end(), one.begin(), one.begin() + 5);
  auto first = next_packet(stream, 1024);
  ASSERT_TRUE(first);
  ASSERT_TRUE(first->has_value());
  EXPECT_EQ((*first)->type, PacketType::command);
  EXPECT_EQ((*first)->size_bytes, one.size());
  const auto text = packet_text(**first);
  ASSERT_TRUE(text);
  EXPECT_EQ(*text, "GetState");
  auto second = next_packet(std::span<const std::byte>(stream).subspan(one.size()), 1024);
  ASSERT_TRUE(second);
  EXPECT_FALSE(second->has_value());  // 5 of 17 bytes

  EXPECT_FALSE(next_packet(bytes({4, 0, 0, 0, 1, 0, 0, 0}), 1024));   // below the header
  EXPECT_FALSE(next_packet(bytes({0, 8, 0, 0, 1, 0, 0, 0}), 1024));   // above the limit
  EXPECT_FALSE(next_packet(bytes({8, 0, 0, 0, 10, 0, 0, 0}), 1024));  // unknown type
  EXPECT_FALSE(packet_text(**next_packet(bytes({9, 0, 0, 0, 1, 0, 0, 0, 'a'}), 1024)));
  EXPECT_FALSE(packet_text(**next_packet(bytes({10, 0, 0, 0, 1, 0, 0, 0, 1, 0}), 1024)));
}

TEST(QtmProtocol, ParsesTheCommandsClientsSend) {
  auto version = parse_command("version 1.25");
  ASSERT_TRUE(version);
  EXPECT_EQ(version->kind, CommandKind::version);
  EXPECT_EQ(version->set_minor_version, 25);
  EXPECT_FALSE(parse_command("Version 1.29"));
  EXPECT_FALSE(parse_command("Version 2.0"));
  EXPECT_FALSE(parse_command("Version 1.7"));
  EXPECT_FALSE(parse_command("Version 1.x"));
  EXPECT_EQ(parse_command("Version")->set_minor_version, std::nullopt);
  EXPECT_EQ(parse_command("QTMVersion")->kind, CommandKind::qtm_version);
  EXPECT_EQ(parse_command("byteorder")->kind, CommandKind::byte_order);
  EXPECT_EQ(parse_command("GetState")->kind, CommandKind::get_state);
  EXPECT_EQ(parse_command("Quit")->kind, CommandKind::quit);
  EXPECT_EQ(parse_command("Disconnect")->kind, CommandKind::quit);

  auto params = parse_command("GetParameters General 3D 6D");
  ASSERT_TRUE(params);
  EXPECT_TRUE(params->parameters_general);
  EXPECT_TRUE(params->parameters_3d);
  EXPECT_FALSE(params->parameters_all);
  EXPECT_TRUE(parse_command("getparameters all")->parameters_all);
  EXPECT_FALSE(parse_command("GetParameters Bogus"));
  EXPECT_FALSE(parse_command("GetParameters"));

  auto all = parse_command("StreamFrames AllFrames 3D 3DRes");
  ASSERT_TRUE(all);
  EXPECT_EQ(all->kind, CommandKind::stream_frames);
  EXPECT_EQ(all->rate.kind, StreamRate::Kind::all_frames);
  EXPECT_EQ(all->components, component_3d | component_3d_residual);
  auto freq = parse_command("streamframes frequency:60 3dnolabels");
  ASSERT_TRUE(freq);
  EXPECT_EQ(freq->rate.kind, StreamRate::Kind::frequency);
  EXPECT_EQ(freq->rate.value, 60u);
  EXPECT_EQ(freq->components, component_3d_no_labels);
  auto div = parse_command("StreamFrames FrequencyDivisor:4 3D");
  ASSERT_TRUE(div);
  EXPECT_EQ(div->rate.kind, StreamRate::Kind::frequency_divisor);
  EXPECT_EQ(div->rate.value, 4u);
  EXPECT_EQ(parse_command("StreamFrames Stop")->kind, CommandKind::stream_frames_stop);
  EXPECT_FALSE(parse_command("StreamFrames FrequencyDivisor:0 3D"));
  EXPECT_FALSE(parse_command("StreamFrames Frequency:-3 3D"));
  EXPECT_FALSE(parse_command("StreamFrames AllFrames"));
  EXPECT_FALSE(parse_command("StreamFrames AllFrames 6D"));
  EXPECT_FALSE(parse_command("StreamFrames AllFrames UDP:4545 3D"));
  EXPECT_EQ(parse_command("GetCurrentFrame 3DRes")->components, component_3d_residual);
  EXPECT_FALSE(parse_command("GetCurrentFrame"));
  EXPECT_FALSE(parse_command(""));
  EXPECT_FALSE(parse_command("Start"));
}

TEST(QtmProtocol, ParametersXmlHasLabelsFrequencyAndAxis) {
  Parameters p;
  p.frequency_hz = 239.9;
  p.labels = {"L knee", "a<b&c"};
  p.axis_upwards = "+Y";
  const std::string xml = parameters_xml(p, true, true, 25);
  EXPECT_EQ(xml.rfind("<QTM_Parameters_Ver_1.25>\n", 0), 0u);
  EXPECT_NE(xml.find("<Frequency>240</Frequency>"), std::string::npos);
  EXPECT_NE(xml.find("<AxisUpwards>+Y</AxisUpwards>"), std::string::npos);
  EXPECT_NE(xml.find("<Labels>2</Labels>"), std::string::npos);
  EXPECT_NE(xml.find("<Name>L knee</Name>"), std::string::npos);
  EXPECT_NE(xml.find("<Name>a&lt;b&amp;c</Name>"), std::string::npos);
  const std::string only_3d = parameters_xml(p, false, true, 28);
  EXPECT_EQ(only_3d.find("<General>"), std::string::npos);
  EXPECT_NE(only_3d.find("</QTM_Parameters_Ver_1.28>"), std::string::npos);
}

TEST(QtmProtocol, ParametersXmlParsesBack) {
  Parameters p;
  p.frequency_hz = 120.0;
  p.labels = {"L knee", "a<b&c", "'q\""};
  p.axis_upwards = "-Y";
  const std::optional<Parameters> back = parse_parameters_xml(parameters_xml(p, true, true, 25));
  ASSERT_TRUE(back);
  EXPECT_EQ(back->labels, p.labels);
  EXPECT_EQ(back->frequency_hz, 120.0);
  EXPECT_EQ(back->axis_upwards, "-Y");
  const std::optional<Parameters> only_3d =
      parse_parameters_xml(parameters_xml(p, false, true, 25));
  ASSERT_TRUE(only_3d);
  EXPECT_EQ(only_3d->frequency_hz, 0.0);
  EXPECT_FALSE(parse_parameters_xml(parameters_xml(p, true, false, 25)));
  // The Labels count must agree with the labels.
  EXPECT_FALSE(parse_parameters_xml(
      "<QTM_Parameters_Ver_1.25><The_3D><Labels>2</Labels><Label><Name>a</Name></Label>"
      "</The_3D></QTM_Parameters_Ver_1.25>"));
  const auto empty = parse_parameters_xml(
      "<QTM_Parameters_Ver_1.25><The_3D><Labels>0</Labels></The_3D></QTM_Parameters_Ver_1.25>");
  ASSERT_TRUE(empty);
  EXPECT_TRUE(empty->labels.empty());
}

// Property: whatever is encoded decodes to the same floats (bitwise, NaN included).
TEST(QtmProtocol, DataRoundTripsForRandomFrames) {
  std::mt19937 rng(20);
  std::uniform_int_distribution<int> count(0, 300);
  std::uniform_real_distribution<float> value(-5000.0F, 5000.0F);
  for (int trial = 0; trial < 200; ++trial) {
    const auto markers = static_cast<std::size_t>(count(rng));
    std::vector<float> xyz(3 * markers);
    std::vector<float> residual(markers);
    for (float& f : xyz) f = (rng() % 7 == 0) ? NAN : value(rng);
    for (float& f : residual) f = (rng() % 5 == 0) ? NAN : std::abs(value(rng)) / 100.0F;
    DataFrame frame{static_cast<std::uint64_t>(rng()), static_cast<std::uint32_t>(rng()), xyz,
                    residual};
    const std::uint8_t components = static_cast<std::uint8_t>(1 + rng() % 7);
    std::vector<std::byte> out;
    encode_data(frame, components, out);
    const auto packet = next_packet(out, 1U << 24);
    ASSERT_TRUE(packet && packet->has_value());
    const Result<DecodedFrame> decoded = decode_data(**packet);
    ASSERT_TRUE(decoded) << to_string(decoded.error());
    EXPECT_EQ(decoded->frame_number, frame.frame_number);
    EXPECT_EQ(decoded->timestamp_us, frame.timestamp_us);
    const bool positions = (components & (component_3d | component_3d_residual)) != 0;
    EXPECT_EQ(decoded->has_3d, (components & component_3d) != 0);
    EXPECT_EQ(decoded->has_residual, (components & component_3d_residual) != 0);
    if (positions && markers > 0) {
      ASSERT_EQ(decoded->xyz_mm.size(), xyz.size());
      EXPECT_EQ(std::memcmp(decoded->xyz_mm.data(), xyz.data(), 4 * xyz.size()), 0);
      if (decoded->has_residual) {
        EXPECT_EQ(std::memcmp(decoded->residual_mm.data(), residual.data(), 4 * markers), 0);
      }
    }
    // Every truncation of the payload is an error, not a crash.
    for (std::size_t cut = 8; cut < out.size(); cut += 1 + out.size() / 16) {
      Packet shorter = **packet;
      shorter.payload = shorter.payload.first(cut - 8);
      EXPECT_FALSE(decode_data(shorter)) << cut;
    }
  }
}

}  // namespace
}  // namespace markerfill::bridges::qtm
