// Golden tests of the NatNet decoder on packets recorded from Motive 2.1 (NatNet 3.0), checked
// against what OptiTrack's own SampleClient printed for that session.
#include "markerfill/bridges/natnet_decoder.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <random>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "markerfill/bridges/natnet_mapping.hpp"
#include "natnet_test_support.hpp"
#include "pcapng_reader.hpp"

namespace markerfill::bridges::natnet {
namespace {

using testing::bundled_natnet;
using testing::read_bytes;
using testing::shared_natnet;

const Version v3{3, 0, 0, 0};

Packet packet_of(const std::vector<std::byte>& bytes) {
  Result<Packet> p = split_packet(bytes);
  EXPECT_TRUE(p.ok());
  return p.ok() ? *p : Packet{};
}

// "%3.2f" as SampleClient's C runtime (Windows) prints it: the value to 17 significant digits,
// then rounded half away from zero (glibc rounds the exact binary value, half to even).
std::string f2(double value) {
  char exact[512];
  const double magnitude = std::fabs(value);
  const int integer_digits = magnitude >= 1.0 ? 1 + static_cast<int>(std::log10(magnitude)) : 1;
  std::snprintf(exact, sizeof exact, "%.*f", std::max(3, 17 - integer_digits), magnitude);
  std::string digits(exact);
  const std::size_t point = digits.find('.');
  std::string kept = digits.substr(0, point) + digits.substr(point + 1, 2);
  if (digits[point + 3] >= '5') {
    std::size_t i = kept.size();
    while (i > 0) {
      --i;
      if (kept[i] == '9') {
        kept[i] = '0';
      } else {
        ++kept[i];
        break;
      }
      if (i == 0) kept.insert(kept.begin(), '1');
    }
  }
  std::string out = kept.substr(0, kept.size() - 2) + "." + kept.substr(kept.size() - 2);
  const bool zero = out.find_first_not_of("0.") == std::string::npos;
  return (std::signbit(value) && !zero ? "-" : (std::signbit(value) ? "-" : "")) + out;
}

TEST(NatNetDecoder, ServerInfoAsSampleClientPrintedIt) {
  const std::vector<std::byte> bytes = read_bytes(bundled_natnet("serverinfo_packet_v3.bin"));
  const Packet p = packet_of(bytes);
  ASSERT_EQ(p.message_id, static_cast<std::uint16_t>(MessageId::server_info));
  Result<ServerInfo> info = decode_server_info(p.payload);
  ASSERT_TRUE(info.ok());
  // "Application: Motive (ver. 2.1.0.0)", "NatNet Version: 3.0.0.0"
  EXPECT_EQ(info->application, "Motive");
  EXPECT_EQ(to_string(info->application_version), "2.1.0.0");
  EXPECT_EQ(to_string(info->natnet_version), "3.0.0.0");
  ASSERT_TRUE(info->has_connection_info);
  EXPECT_EQ(info->data_port, 1511);
  EXPECT_TRUE(info->multicast);
  EXPECT_EQ(info->multicast_group, (std::array<std::uint8_t, 4>{239, 255, 42, 99}));
  EXPECT_EQ(info->high_resolution_clock_hz, 3312787u);
}

TEST(NatNetDecoder, ModelDefinitionsAsSampleClientPrintedThem) {
  const std::vector<std::byte> bytes = read_bytes(bundled_natnet("modeldef_packet_v3.bin"));
  const Packet p = packet_of(bytes);
  ASSERT_EQ(p.message_id, static_cast<std::uint16_t>(MessageId::model_definitions));
  Result<ModelDefinitions> defs = decode_model_definitions(p.payload, v3);
  ASSERT_TRUE(defs.ok()) << to_string(defs.error());
  // "Received 3 Data Descriptions": #0 type 1 (rigid body), #1 and #2 type 0 (marker sets).
  ASSERT_EQ(defs->rigid_bodies.size(), 1u);
  ASSERT_EQ(defs->marker_sets.size(), 2u);
  EXPECT_TRUE(defs->skeletons.empty());
  EXPECT_EQ(defs->other_descriptions, 0u);
  const RigidBodyDescription& body = defs->rigid_bodies[0];
  EXPECT_EQ(body.name, "RaceQuad");
  EXPECT_EQ(body.id, 2);
  EXPECT_EQ(body.parent_id, -1);
  EXPECT_EQ(f2(body.offset.x) + "," + f2(body.offset.y) + "," + f2(body.offset.z),
            "0.00,0.00,0.00");
  // "Marker #k: Position: ..." as SampleClient printed them.
  const std::vector<std::string> printed_offsets = {"0.16, 0.04, -0.03", "-0.03, 0.04, -0.02",
                                                    "0.19, -0.03, 0.15", "-0.07, 0.00, 0.03",
                                                    "-0.06, -0.03, -0.14"};
  ASSERT_EQ(body.marker_offsets.size(), 5u);
  for (std::size_t k = 0; k < 5; ++k) {
    const Vec3& v = body.marker_offsets[k];
    EXPECT_EQ(f2(v.x) + ", " + f2(v.y) + ", " + f2(v.z), printed_offsets[k]) << k;
  }
  EXPECT_EQ(defs->marker_sets[0].name, "RaceQuad");
  EXPECT_EQ(defs->marker_sets[0].marker_names,
            (std::vector<std::string>{"Marker1", "Marker2", "Marker3", "Marker4", "Marker5"}));
  EXPECT_EQ(defs->marker_sets[1].name, "all");
  EXPECT_EQ(defs->marker_sets[1].marker_names,
            (std::vector<std::string>{"RaceQuad_1", "RaceQuad_2", "RaceQuad_3", "RaceQuad_4",
                                      "RaceQuad_5"}));

  const LabelTable table(*defs);
  EXPECT_EQ(table.labels(),
            (std::vector<std::string>{"RaceQuad:Marker1", "RaceQuad:Marker2", "RaceQuad:Marker3",
                                      "RaceQuad:Marker4", "RaceQuad:Marker5"}));
  EXPECT_EQ(table.index_of((2u << 16) | 1u), 0);
  EXPECT_EQ(table.index_of((2u << 16) | 5u), 4);
  EXPECT_EQ(table.index_of((2u << 16) | 6u), -1);
  EXPECT_EQ(table.index_of(50007u), -1);
}

// One frame as SampleClient printed it (the fields it prints, as it formats them).
struct PrintedFrame {
  std::int32_t frame_id = 0;
  std::vector<std::string> lines;  // normalised: every field line of the frame, in order
};

// The text SampleClient 3.0 prints for one decoded frame.
std::vector<std::string> print_like_sample_client(const FrameOfData& f, std::uint64_t clock_hz) {
  std::vector<std::string> out;
  char text[256];
  out.push_back("Timestamp : " + f2(f.timestamp_s));
  const double software_ms =
      static_cast<double>(f.transmit_ticks - f.data_received_ticks) * 1000.0 / clock_hz;
  const double system_ms =
      static_cast<double>(f.transmit_ticks - f.mid_exposure_ticks) * 1000.0 / clock_hz;
  out.push_back("Software latency : " + f2(software_ms) + " milliseconds");
  out.push_back("System latency : " + f2(system_ms) + " milliseconds");
  out.push_back("Timecode : " + timecode_string(f.timecode, f.timecode_subframe));
  out.push_back("Other Markers [Count=" + std::to_string(f.other_markers.size()) + "]");
  for (std::size_t i = 0; i < f.other_markers.size(); ++i) {
    const Vec3& v = f.other_markers[i];
    out.push_back("Other Marker " + std::to_string(i) + " : " + f2(v.x) + "\t" + f2(v.y) + "\t" +
                  f2(v.z));
  }
  out.push_back("Rigid Bodies [Count=" + std::to_string(f.rigid_bodies.size()) + "]");
  for (const RigidBodyData& b : f.rigid_bodies) {
    out.push_back("Rigid Body [ID=" + std::to_string(b.id) + "  Error=" + f2(b.mean_error) +
                  "  Valid=" + (b.tracking_valid() ? "1" : "0") + "]");
    out.emplace_back("\tx\ty\tz\tqx\tqy\tqz\tqw");
    out.push_back("\t" + f2(b.position.x) + "\t" + f2(b.position.y) + "\t" + f2(b.position.z) +
                  "\t" + f2(b.orientation[0]) + "\t" + f2(b.orientation[1]) + "\t" +
                  f2(b.orientation[2]) + "\t" + f2(b.orientation[3]));
  }
  out.push_back("Skeletons [Count=" + std::to_string(f.skeletons.size()) + "]");
  out.push_back("Labeled Markers [Count=" + std::to_string(f.labeled_markers.size()) + "]");
  for (const LabeledMarker& m : f.labeled_markers) {
    std::snprintf(text, sizeof text,
                  "Labeled Marker [ModelID=%d, MarkerID=%d, Occluded=%d, PCSolved=%d, "
                  "ModelSolved=%d] ",
                  m.model_id(), m.marker_id(), m.occluded() ? 1 : 0, m.point_cloud_solved() ? 1 : 0,
                  m.model_solved() ? 1 : 0);
    out.push_back(std::string(text) + "[size=" + f2(m.size) + "] [pos=" + f2(m.position.x) + "," +
                  f2(m.position.y) + "," + f2(m.position.z) + "]");
  }
  out.push_back("Force Plate [Count=" + std::to_string(f.force_plates) + "]");
  out.push_back("Device [Count=" + std::to_string(f.devices) + "]");
  return out;
}

// SampleClient_output.txt split into frames; lines that are not frame fields (its own
// messages printed between them by another thread) are left out.
std::map<std::int32_t, PrintedFrame> parse_sample_client(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::map<std::int32_t, PrintedFrame> frames;
  PrintedFrame* current = nullptr;
  const std::regex field(
      "^(Timestamp|Software latency|System latency|Timecode|Other Marker|Rigid Bod|\t[x0-9-]|"
      "Skeletons|Labeled Marker|Force Plate|Device).*");
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.rfind("FrameID : ", 0) == 0) {
      const std::int32_t id = std::stoi(line.substr(10));
      current = &frames[id];
      current->frame_id = id;
      continue;
    }
    if (current != nullptr && std::regex_match(line, field)) current->lines.push_back(line);
  }
  return frames;
}

TEST(NatNetDecoder, BundledFrameAsSampleClientPrintedIt) {
  const std::vector<std::byte> bytes = read_bytes(bundled_natnet("mocapframe_packet_v3.bin"));
  const Packet p = packet_of(bytes);
  ASSERT_EQ(p.message_id, static_cast<std::uint16_t>(MessageId::frame_of_data));
  FrameOfData frame;
  ASSERT_TRUE(decode_frame_into(p.payload, v3, frame).ok());
  EXPECT_EQ(frame.frame_number, 162734);
  EXPECT_TRUE(frame.marker_sets.empty());
  EXPECT_FALSE(frame.tracked_models_changed());
  // SampleClient's lines for FrameID 162734 (the first frame of raw/SampleClient_output.txt).
  const std::vector<std::string> expected = {
      "Timestamp : 1356.12",
      "Software latency : 0.88 milliseconds",
      "System latency : 5.50 milliseconds",
      "Timecode : 00:00:00:00.0",
      "Other Markers [Count=5]",
      "Other Marker 0 : 0.13\t1.51\t-0.89",
      "Other Marker 1 : 0.21\t1.48\t-0.71",
      "Other Marker 2 : -0.05\t1.43\t-0.83",
      "Other Marker 3 : 0.18\t1.44\t-0.65",
      "Other Marker 4 : 0.32\t1.41\t-0.75",
      "Rigid Bodies [Count=1]",
      "Rigid Body [ID=2  Error=0.00  Valid=1]",
      "\tx\ty\tz\tqx\tqy\tqz\tqw",
      "\t0.17\t1.45\t-0.73\t-0.05\t0.51\t0.04\t-0.86",
      "Skeletons [Count=0]",
      "Labeled Markers [Count=6]",
      "Labeled Marker [ModelID=2, MarkerID=1, Occluded=0, PCSolved=1, ModelSolved=0] "
      "[size=0.02] [pos=0.13,1.51,-0.89]",
      "Labeled Marker [ModelID=2, MarkerID=2, Occluded=0, PCSolved=1, ModelSolved=0] "
      "[size=0.02] [pos=0.21,1.48,-0.71]",
      "Labeled Marker [ModelID=2, MarkerID=3, Occluded=0, PCSolved=1, ModelSolved=0] "
      "[size=0.02] [pos=-0.05,1.43,-0.83]",
      "Labeled Marker [ModelID=2, MarkerID=4, Occluded=0, PCSolved=1, ModelSolved=0] "
      "[size=0.02] [pos=0.18,1.44,-0.65]",
      "Labeled Marker [ModelID=2, MarkerID=5, Occluded=0, PCSolved=1, ModelSolved=0] "
      "[size=0.02] [pos=0.32,1.41,-0.75]",
      "Labeled Marker [ModelID=0, MarkerID=50007, Occluded=0, PCSolved=1, ModelSolved=0] "
      "[size=0.02] [pos=0.17,1.51,-0.84]",
      "Force Plate [Count=0]",
      "Device [Count=0]",
  };
  EXPECT_EQ(print_like_sample_client(frame, 3312787), expected);
  EXPECT_TRUE(frame.labeled_markers[5].unlabeled());
  EXPECT_TRUE(frame.labeled_markers[0].has_model());
}

TEST(NatNetDecoder, OccludedFrameFlagsItsOccludedMarker) {
  const std::vector<std::byte> bytes =
      read_bytes(bundled_natnet("mocapframe_packet_occluded_v3.bin"));
  const Packet p = packet_of(bytes);
  FrameOfData frame;
  ASSERT_TRUE(decode_frame_into(p.payload, v3, frame).ok());
  ASSERT_EQ(frame.marker_sets.size(), 2u);
  EXPECT_EQ(frame.marker_sets[0].name, "FakeTree");
  EXPECT_EQ(frame.marker_sets[1].name, "all");
  EXPECT_EQ(frame.marker_sets[0].positions.size(), 5u);
  ASSERT_EQ(frame.rigid_bodies.size(), 1u);
  EXPECT_EQ(frame.rigid_bodies[0].id, 7);
  // Marker sets carry all five markers; the labelled list has four, one of them occluded.
  ASSERT_EQ(frame.labeled_markers.size(), 4u);
  int occluded = 0;
  for (const LabeledMarker& m : frame.labeled_markers) {
    EXPECT_EQ(m.model_id(), 7);
    occluded += m.occluded() ? 1 : 0;
  }
  EXPECT_EQ(occluded, 1);
  // The occluded marker becomes missing; the others arrive in mm.
  ModelDefinitions defs;
  RigidBodyDescription body;
  body.name = "FakeTree";
  body.id = 7;
  body.marker_offsets.resize(5);
  defs.rigid_bodies.push_back(body);
  const LabelTable table(defs);
  protocol::FrameMessage out;
  const FrameTally tally = to_protocol_frame(frame, table, SourceFilledPolicy::missing, out);
  EXPECT_EQ(tally.occluded, 1u);
  EXPECT_EQ(tally.observed + tally.source_filled, 3u);
  ASSERT_EQ(out.states.size(), 5u);
  for (const LabeledMarker& m : frame.labeled_markers) {
    const std::size_t k = static_cast<std::size_t>(table.index_of(m.id));
    if (m.occluded()) {
      EXPECT_EQ(out.states[k], protocol::MarkerState::missing);
      EXPECT_TRUE(std::isnan(out.positions_mm[3 * k]));
    } else if (!m.model_solved() || m.point_cloud_solved()) {
      EXPECT_EQ(out.states[k], protocol::MarkerState::observed);
      EXPECT_DOUBLE_EQ(out.positions_mm[3 * k + 1], 1000.0 * m.position.y);
    }
  }
}

TEST(NatNetDecoder, MappingTakesMetresToMillimetresAndDropsUnlabelled) {
  const std::vector<std::byte> frame_bytes = read_bytes(bundled_natnet("mocapframe_packet_v3.bin"));
  const std::vector<std::byte> def_bytes = read_bytes(bundled_natnet("modeldef_packet_v3.bin"));
  FrameOfData frame;
  ASSERT_TRUE(decode_frame_into(packet_of(frame_bytes).payload, v3, frame).ok());
  Result<ModelDefinitions> defs = decode_model_definitions(packet_of(def_bytes).payload, v3);
  ASSERT_TRUE(defs.ok());
  const LabelTable table(*defs);
  protocol::FrameMessage out;
  const FrameTally tally = to_protocol_frame(frame, table, SourceFilledPolicy::missing, out);
  EXPECT_EQ(tally.observed, 5u);
  EXPECT_EQ(tally.unlabeled, 1u);
  ASSERT_EQ(out.states.size(), 5u);
  for (std::size_t k = 0; k < 5; ++k) {
    const LabeledMarker& m = frame.labeled_markers[k];
    EXPECT_EQ(out.states[k], protocol::MarkerState::observed);
    EXPECT_DOUBLE_EQ(out.positions_mm[3 * k + 0], 1000.0 * m.position.x);
    EXPECT_DOUBLE_EQ(out.positions_mm[3 * k + 1], 1000.0 * m.position.y);
    EXPECT_DOUBLE_EQ(out.positions_mm[3 * k + 2], 1000.0 * m.position.z);
  }
  EXPECT_NEAR(out.positions_mm[0], 127.2, 0.1);  // printed as 0.13 m
}

TEST(NatNetDecoder, SourceFilledMarkersFollowThePolicy) {
  ModelDefinitions defs;
  RigidBodyDescription body;
  body.name = "Wand";
  body.id = 3;
  body.marker_offsets.resize(2);
  defs.rigid_bodies.push_back(body);
  const LabelTable table(defs);
  FrameOfData frame;
  LabeledMarker seen;
  seen.id = (3u << 16) | 1u;
  seen.position = {0.5F, 1.0F, -0.25F};
  seen.params = 0x0a;  // PointCloudSolved | HasModel
  LabeledMarker solved = seen;
  solved.id = (3u << 16) | 2u;
  solved.params = 0x0c;  // ModelSolved | HasModel: the source filled it
  frame.labeled_markers = {seen, solved};
  protocol::FrameMessage out;
  FrameTally tally = to_protocol_frame(frame, table, SourceFilledPolicy::source_filled, out);
  EXPECT_EQ(tally.observed, 1u);
  EXPECT_EQ(tally.source_filled, 1u);
  EXPECT_EQ(out.states[0], protocol::MarkerState::observed);
  EXPECT_EQ(out.states[1], protocol::MarkerState::source_filled);
  EXPECT_DOUBLE_EQ(out.positions_mm[3], 500.0);
  EXPECT_DOUBLE_EQ(out.positions_mm[5], -250.0);
  tally = to_protocol_frame(frame, table, SourceFilledPolicy::missing, out);
  EXPECT_EQ(out.states[1], protocol::MarkerState::missing);
  EXPECT_TRUE(std::isnan(out.positions_mm[3]));
  tally = to_protocol_frame(frame, table, SourceFilledPolicy::observed, out);
  EXPECT_EQ(out.states[1], protocol::MarkerState::observed);
  EXPECT_DOUBLE_EQ(out.positions_mm[4], 1000.0);
}

TEST(NatNetDecoder, CaptureTimesFollowTheServerClock) {
  FrameOfData a;
  a.mid_exposure_ticks = 1'000'000;
  a.data_received_ticks = 1'010'000;
  a.transmit_ticks = 1'018'204;
  FrameOfData b = a;
  b.mid_exposure_ticks += 27'607;  // 1/120 s at 3 312 787 Hz
  b.data_received_ticks += 27'607;
  b.transmit_ticks += 27'607;
  CaptureClock clock(3'312'787);
  const std::int64_t receive = 1'700'000'000'000'000'000;
  const std::int64_t ta = clock.capture_time_ns(a, receive);
  // Received 3 ms later than the server clock says: jitter does not move the capture time.
  const std::int64_t tb = clock.capture_time_ns(b, receive + 8'333'000 + 3'000'000);
  EXPECT_EQ(receive - ta, 18'204LL * 1'000'000'000LL / 3'312'787);
  EXPECT_NEAR(static_cast<double>(tb - ta), 27'607.0 * 1e9 / 3'312'787.0, 1.0);
  EXPECT_EQ(clock.anchors(), 1u);
  // A restarted server (clock back at zero) re-anchors.
  FrameOfData c = a;
  c.mid_exposure_ticks = 10;
  c.data_received_ticks = 20;
  c.transmit_ticks = 30;
  EXPECT_LE(clock.capture_time_ns(c, receive + 1'000'000'000), receive + 1'000'000'000);
  EXPECT_EQ(clock.anchors(), 2u);
}

TEST(NatNetDecoder, NewerMajorVersionIsAnErrorNotGarbage) {
  const std::vector<std::byte> bytes = read_bytes(bundled_natnet("mocapframe_packet_v3.bin"));
  FrameOfData frame;
  const Expected<void, DecodeError> r =
      decode_frame_into(packet_of(bytes).payload, Version{5, 0, 0, 0}, frame);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error(), DecodeError::unsupported_version);
  const std::vector<std::byte> defs = read_bytes(bundled_natnet("modeldef_packet_v3.bin"));
  Result<ModelDefinitions> d = decode_model_definitions(packet_of(defs).payload, Version{5, 0});
  ASSERT_FALSE(d.ok());
  EXPECT_EQ(d.error(), DecodeError::unsupported_version);
}

TEST(NatNetDecoder, EveryTruncationIsAnErrorAndHeaderSizesAreChecked) {
  const std::vector<std::byte> bytes = read_bytes(bundled_natnet("mocapframe_packet_v3.bin"));
  const Packet p = packet_of(bytes);
  FrameOfData frame;
  // The frame ends in a 4-byte end-of-data marker that the layout does not need.
  for (std::size_t n = 0; n + 4 < p.payload.size(); ++n) {
    EXPECT_FALSE(decode_frame_into(p.payload.first(n), v3, frame).ok()) << n;
  }
  const std::vector<std::byte> defs = read_bytes(bundled_natnet("modeldef_packet_v3.bin"));
  const Packet d = packet_of(defs);
  for (std::size_t n = 0; n < d.payload.size(); ++n) {
    EXPECT_FALSE(decode_model_definitions(d.payload.first(n), v3).ok()) << n;
  }
  std::vector<std::byte> short_datagram(bytes.begin(), bytes.end() - 1);
  Result<Packet> s = split_packet(short_datagram);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.error(), DecodeError::size_mismatch);
  EXPECT_FALSE(split_packet(std::span<const std::byte>(bytes).first(3)).ok());
}

TEST(NatNetDecoder, TenThousandMutatedPacketsNeverCrashAndEveryResultIsCounted) {
  const std::vector<std::vector<std::byte>> seeds = {
      read_bytes(bundled_natnet("mocapframe_packet_v3.bin")),
      read_bytes(bundled_natnet("mocapframe_packet_occluded_v3.bin")),
      read_bytes(bundled_natnet("modeldef_packet_v3.bin")),
      read_bytes(bundled_natnet("serverinfo_packet_v3.bin"))};
  std::mt19937 random(20);
  FrameOfData frame;
  std::size_t accepted = 0;
  std::size_t rejected = 0;
  for (int i = 0; i < 10000; ++i) {
    std::vector<std::byte> bytes;
    if (i % 4 == 3) {
      bytes.resize(random() % 400);
      for (std::byte& b : bytes) b = static_cast<std::byte>(random());
    } else {
      bytes = seeds[static_cast<std::size_t>(i) % seeds.size()];
      const int edits = 1 + static_cast<int>(random() % 8);
      for (int e = 0; e < edits && !bytes.empty(); ++e) {
        bytes[random() % bytes.size()] = static_cast<std::byte>(random());
      }
      if (random() % 3 == 0) bytes.resize(random() % (bytes.size() + 1));
    }
    Result<Packet> p = split_packet(bytes);
    if (!p.ok()) {
      ++rejected;
      continue;
    }
    const Version version{static_cast<std::uint8_t>(2 + random() % 3),
                          static_cast<std::uint8_t>(random() % 12), 0, 0};
    bool ok = false;
    switch (p->message_id) {
      case 1:
        ok = decode_server_info(p->payload).ok();
        break;
      case 5:
        ok = decode_model_definitions(p->payload, version).ok();
        break;
      default:
        ok = decode_frame_into(p->payload, version, frame).ok();
        break;
    }
    ++(ok ? accepted : rejected);
  }
  EXPECT_EQ(accepted + rejected, 10000u);
  EXPECT_GT(rejected, 0u);
}

// Every frame the recorded session carried, decoded from the pcap, as SampleClient printed it.
TEST(NatNetDecoder, RecordedSessionFramesAsSampleClientPrintedThem) {
  const std::filesystem::path pcap = shared_natnet("raw/traffic.pcapng");
  const std::filesystem::path printed = shared_natnet("raw/SampleClient_output.txt");
  if (!std::filesystem::exists(pcap) || !std::filesystem::exists(printed)) {
    GTEST_SKIP() << "../shared/data/natnet is absent";
  }
  std::string problem;
  const std::optional<std::vector<testing::UdpDatagram>> datagrams =
      testing::read_pcapng_udp(pcap, problem);
  ASSERT_TRUE(datagrams) << problem;
  std::uint64_t clock_hz = 0;
  std::map<std::int32_t, FrameOfData> frames;
  for (const testing::UdpDatagram& d : *datagrams) {
    Result<Packet> p = split_packet(d.payload);
    ASSERT_TRUE(p.ok());
    if (p->message_id == static_cast<std::uint16_t>(MessageId::server_info)) {
      Result<ServerInfo> info = decode_server_info(p->payload);
      ASSERT_TRUE(info.ok());
      clock_hz = info->high_resolution_clock_hz;
    } else if (p->message_id == static_cast<std::uint16_t>(MessageId::frame_of_data)) {
      FrameOfData f;
      ASSERT_TRUE(decode_frame_into(p->payload, v3, f).ok());
      frames[f.frame_number] = f;
    }
  }
  EXPECT_EQ(frames.size(), 518u);
  ASSERT_GT(clock_hz, 0u);
  const std::map<std::int32_t, PrintedFrame> expected = parse_sample_client(printed);
  ASSERT_EQ(expected.size(), 251u);
  for (const auto& [id, lines] : expected) {
    const auto found = frames.find(id);
    ASSERT_NE(found, frames.end()) << "frame " << id << " is not in the capture";
    const std::vector<std::string> got = print_like_sample_client(found->second, clock_hz);
    ASSERT_EQ(got.size(), lines.lines.size()) << "frame " << id;
    for (std::size_t i = 0; i < got.size(); ++i) {
      EXPECT_EQ(got[i], lines.lines[i]) << "frame " << id << ", line " << i;
    }
  }
}

}  // namespace
}  // namespace markerfill::bridges::natnet
