#include "markerfill/formats/c3d_reader.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "c3d_common.hpp"
#include "markerfill/formats/c3d_writer.hpp"
#include "test_support.hpp"

namespace markerfill::formats {
namespace {

using testing::bundled;
using testing::file_bytes;

Trial read_bundled(const std::string& name) {
  Result<Trial> trial = read_c3d(bundled(name));
  EXPECT_TRUE(trial.ok()) << trial.error().message;
  return trial.ok() ? std::move(trial).value() : Trial{};
}

// ---------------------------------------------------------------------------------------------
// Golden facts. Header values, label lists and missing counts are those of
// /work/shared/data/MANIFEST.md; spot coordinates and residuals were decoded from the raw bytes
// with tests/formats/tools/c3d_spot_values.py (struct-only Python, independent of this reader).

struct Spot {
  std::ptrdiff_t frame;
  std::ptrdiff_t marker;
  double x, y, z;
  double residual;  // NaN = missing sample
};

struct Golden {
  const char* file;
  const char* format_prefix;
  std::ptrdiff_t frames;
  std::ptrdiff_t markers;
  double rate_hz;
  const char* units;
  std::int64_t first_frame;
  std::ptrdiff_t missing;
  const char* first_label;
  const char* last_label;
  std::vector<Spot> spots;
};

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

const std::vector<Golden>& goldens() {
  static const std::vector<Golden> all = {
      {"c3dorg-sample01_Eb015pi.c3d",
       "C3D Intel int16, POINT:SCALE 0.0833333",
       450,
       26,
       50.0,
       "mm",
       1,
       226,
       "RFT1",
       "pv4",
       {{0, 0, 248.58334074169397, 226.83334009349346, 37.41666778177023, 1.3333333730697632},
        {225, 13, -105.75000315159559, 1134.8333671540022, 287.2500085607171, 0.833333358168602},
        {225, 0, 231.5833402350545, 820.9166911318898, 37.41666778177023, 1.7500000521540642},
        {449, 25, 0, 0, 0, kNan},
        {0, 3, 0, 0, 0, kNan}}},
      {"c3dorg-sample01_Eb015pr.c3d",
       "C3D Intel float, POINT:SCALE -0.0833333",
       450,
       26,
       50.0,
       "mm",
       1,
       226,
       "RFT1",
       "pv4",
       {{0, 0, 248.58334350585938, 226.83334350585938, 37.41666793823242, 1.3333333730697632},
        {225, 13, -105.75, 1134.8333740234375, 287.25, 0.833333358168602},
        {225, 0, 231.58334350585938, 820.9166870117188, 37.41666793823242, 1.7500000521540642},
        {449, 25, 0, 0, 0, kNan}}},
      {"c3dorg-sample01_Eb015sr.c3d",
       "C3D MIPS float, POINT:SCALE -0.0833333",
       450,
       26,
       50.0,
       "mm",
       1,
       226,
       "RFT1",
       "pv4",
       {{0, 0, 248.58334350585938, 226.83334350585938, 37.41666793823242, 1.3333333730697632},
        {225, 13, -105.75, 1134.8333740234375, 287.25, 0.833333358168602},
        {449, 25, 0, 0, 0, kNan}}},
      {"c3dorg-sample01_Eb015vi.c3d",
       "C3D DEC int16, POINT:SCALE 0.0833333",
       450,
       26,
       50.0,
       "mm",
       1,
       226,
       "RFT1",
       "pv4",
       {{0, 0, 248.58334074169397, 226.83334009349346, 37.41666778177023, 1.3333333730697632},
        {225, 13, -105.75000315159559, 1134.8333671540022, 287.2500085607171, 0.833333358168602},
        {449, 25, 0, 0, 0, kNan}}},
      {"c3dorg-sample03_gait-raw.c3d",
       "C3D DEC int16, POINT:SCALE 0.166829",
       142,
       27,
       50.0,
       "mm",
       1,
       2089,
       "SACR",
       "RWRI",
       {{0, 0, -479.80120372772217, 525.8461036682129, 953.9302096366882, 1.0009760856628418},
        {71, 0, 1413.878720998764, 582.234423160553, 949.9263052940369, 1.1678054332733154},
        {71, 13, 0, 0, 0, kNan},
        {141, 26, 0, 0, 0, kNan}}},
      {"codamotion_ADemo1_float.c3d",
       "C3D Intel float, POINT:SCALE -0.1",
       512,
       24,
       200.0,
       "mm",
       1,
       85,
       "L.Sac.Wand",
       "R.Hip",
       {{0, 0, 1907.9000244140625, -10.90000057220459, 891.9000244140625, 0.10000000149011612},
        {256, 12, -53.20000076293945, 198.5, 881.9000244140625, 0.10000000149011612},
        {511, 23, -1679.5999755859375, 117.20000457763672, 737.5, 0.10000000149011612},
        {1, 0, 0, 0, 0, kNan}}},
      {"codamotion_ADemo1_integer.c3d",
       "C3D Intel int16, POINT:SCALE 0.1",
       512,
       24,
       200.0,
       "mm",
       1,
       85,
       "L.Sac.Wand",
       "R.Hip",
       {{0, 0, 1907.9000284299254, -10.900000162422657, 891.9000132903457, 0.10000000149011612},
        {256, 0, 253.00000376999378, 34.60000051558018, 918.7000136896968, 0.10000000149011612},
        {511, 23, -1679.6000250279903, 117.20000174641609, 737.5000109896064,
         0.10000000149011612}}},
      {"btk_optitrack_mocap36.c3d",
       "C3D Intel float, POINT:SCALE -1",
       1380,
       36,
       100.0,
       "mm",
       1,
       8244,
       "Skeleton_Hip2",
       "Skeleton_RFoot2",
       {{0, 0, -138.3683319091797, 24.722885131835938, 973.5464477539062, 0.0},
        {690, 18, -156.6841278076172, 1481.6287841796875, 1404.58935546875, 0.0},
        {1379, 35, 0, 0, 0, kNan},
        {1151, 0, 0, 0, 0, kNan}}},
      {"ktk_derrick_tennis-serve.c3d",
       "C3D Intel float, POINT:SCALE -1",
       1092,
       39,
       50.0,
       "m",
       1,
       0,
       "Derrick:C7",
       "Derrick:T10",
       {{0, 0, -0.37206408381462097, 2.1586902141571045, 1.4260714054107666, 0.0},
        {546, 19, -0.6253108382225037, 2.166865587234497, 0.19684521853923798, 0.0},
        {1091, 38, -0.31166040897369385, 1.8804073333740234, 1.219107985496521, 0.0}}},
      {"ktk_derrick_tennis-serve-nan.c3d",
       "C3D Intel float, POINT:SCALE -1",
       1092,
       39,
       50.0,
       "m",
       1,
       145,
       "Derrick:C7",
       "Derrick:T10",
       {{546, 0, -0.2849694490432739, 1.7381227016448975, 1.31041419506073, 0.0},
        {1091, 38, -0.31166040897369385, 1.8804073333740234, 1.219107985496521, 0.0},
        {134, 30, 0, 0, 0, kNan}}},
  };
  return all;
}

class C3dGolden : public ::testing::TestWithParam<std::size_t> {};

TEST_P(C3dGolden, HeaderLabelsSpotsAndMissingCount) {
  const Golden& golden = goldens()[GetParam()];
  SCOPED_TRACE(golden.file);
  const Trial trial = read_bundled(golden.file);
  testing::expect_consistent(trial);
  EXPECT_EQ(trial.source_format.rfind(golden.format_prefix, 0), 0U) << trial.source_format;
  EXPECT_EQ(trial.frame_count(), golden.frames);
  EXPECT_EQ(trial.marker_count(), golden.markers);
  EXPECT_EQ(trial.rate_hz, golden.rate_hz);
  EXPECT_EQ(trial.units, golden.units);
  EXPECT_EQ(trial.first_frame, golden.first_frame);
  EXPECT_EQ(missing_sample_count(trial), golden.missing);
  ASSERT_EQ(trial.labels.size(), static_cast<std::size_t>(golden.markers));
  EXPECT_EQ(trial.labels.front(), golden.first_label);
  EXPECT_EQ(trial.labels.back(), golden.last_label);
  ASSERT_EQ(trial.residuals.rows(), golden.frames);
  ASSERT_EQ(trial.residuals.cols(), golden.markers);
  for (const Spot& spot : golden.spots) {
    SCOPED_TRACE("frame " + std::to_string(spot.frame) + " marker " + std::to_string(spot.marker));
    const double x = trial.positions(spot.frame, 3 * spot.marker);
    const double y = trial.positions(spot.frame, 3 * spot.marker + 1);
    const double z = trial.positions(spot.frame, 3 * spot.marker + 2);
    const double residual = trial.residuals(spot.frame, spot.marker);
    if (std::isnan(spot.residual)) {
      EXPECT_TRUE(std::isnan(x) && std::isnan(y) && std::isnan(z));
      EXPECT_TRUE(std::isnan(residual));
    } else {
      EXPECT_DOUBLE_EQ(x, spot.x);
      EXPECT_DOUBLE_EQ(y, spot.y);
      EXPECT_DOUBLE_EQ(z, spot.z);
      EXPECT_DOUBLE_EQ(residual, spot.residual);
    }
  }
  // Every missing sample is NaN in all three coordinates and in the residual.
  for (std::ptrdiff_t f = 0; f < trial.frame_count(); ++f) {
    for (std::ptrdiff_t m = 0; m < trial.marker_count(); ++m) {
      const bool x_nan = std::isnan(trial.positions(f, 3 * m));
      ASSERT_EQ(x_nan, std::isnan(trial.positions(f, 3 * m + 1)));
      ASSERT_EQ(x_nan, std::isnan(trial.positions(f, 3 * m + 2)));
      ASSERT_EQ(x_nan, std::isnan(trial.residuals(f, m)));
    }
  }
}

INSTANTIATE_TEST_SUITE_P(BundledFiles, C3dGolden,
                         ::testing::Range<std::size_t>(0, goldens().size()),
                         [](const ::testing::TestParamInfo<std::size_t>& param) {
                           std::string name = goldens()[param.param].file;
                           for (char& c : name) {
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           }
                           return name;
                         });

std::vector<std::ptrdiff_t> missing_per_marker(const Trial& trial) {
  std::vector<std::ptrdiff_t> counts(static_cast<std::size_t>(trial.marker_count()), 0);
  for (std::ptrdiff_t f = 0; f < trial.frame_count(); ++f) {
    for (std::ptrdiff_t m = 0; m < trial.marker_count(); ++m) {
      counts[static_cast<std::size_t>(m)] += !engine::marker_observed(trial.positions, f, m);
    }
  }
  return counts;
}

TEST(C3dReader, FullLabelListsMatchTheManifest) {
  EXPECT_EQ(read_bundled("c3dorg-sample01_Eb015vi.c3d").labels,
            (std::vector<std::string>{"RFT1", "RFT2", "RFT3", "LFT1", "LFT2", "LFT3", "RSK1",
                                      "RSK2", "RSK3", "RSK4", "LSK1", "LSK2", "LSK3", "LSK4",
                                      "RTH1", "RTH2", "RTH3", "RTH4", "LTH1", "LTH2", "LTH3",
                                      "LTH4", "PV1",  "PV2",  "PV3",  "pv4"}));
  EXPECT_EQ(read_bundled("c3dorg-sample03_gait-raw.c3d").labels,
            (std::vector<std::string>{"SACR", "LASI", "LTHI", "LKNE", "LTIB", "LANK", "LTOE",
                                      "RASI", "RTHI", "RKNE", "RTIB", "RANK", "RTOE", "LKD1",
                                      "LKD2", "LHEE", "LMAK", "RKD1", "RKD2", "RHEE", "RMAK",
                                      "LSHO", "LELB", "LWRI", "RSHO", "RELB", "RWRI"}));
}

// mocap36: the POINT:LABELS parameter has no description length byte; the labels and the
// parameters after it (UNITS, DESCRIPTIONS, FRAMES ...) must still be found.
TEST(C3dReader, OptiTrackLabelsWithoutDescriptionLengthByte) {
  const Trial trial = read_bundled("btk_optitrack_mocap36.c3d");
  EXPECT_EQ(
      trial.labels,
      (std::vector<std::string>{
          "Skeleton_Hip2",    "Skeleton_Hip1",       "Skeleton_Hip4",       "Skeleton_Hip3",
          "Skeleton_Chest1",  "Skeleton_Chest2",     "Skeleton_Chest3",     "Skeleton_Head2",
          "Skeleton_Head1",   "Skeleton_Head3",      "Skeleton_LShoulder2", "Skeleton_LShoulder1",
          "Skeleton_LUArm1",  "Skeleton_LUArm2",     "Skeleton_LHand1",     "Skeleton_LHand2",
          "Skeleton_LHand3",  "Skeleton_RShoulder2", "Skeleton_RShoulder1", "Skeleton_RUArm1",
          "Skeleton_RUArm2",  "Skeleton_RHand1",     "Skeleton_RHand3",     "Skeleton_RHand2",
          "Skeleton_LThigh2", "Skeleton_LThigh1",    "Skeleton_LShin2",     "Skeleton_LShin1",
          "Skeleton_LFoot1",  "Skeleton_LFoot2",     "Skeleton_RThigh2",    "Skeleton_RThigh1",
          "Skeleton_RShin2",  "Skeleton_RShin1",     "Skeleton_RFoot1",     "Skeleton_RFoot2"}));
  // The parameter right after LABELS in this file is DESCRIPTIONS (zero-sized): found.
  EXPECT_TRUE(trial.descriptions.size() == 36U);
  // Every marker misses exactly its last 229 frames (MANIFEST: gaps only at the ends).
  const std::vector<std::ptrdiff_t> counts = missing_per_marker(trial);
  EXPECT_EQ(counts, std::vector<std::ptrdiff_t>(36, 229));
}

TEST(C3dReader, MissingSamplesPerMarkerMatchTheRawBytes) {
  EXPECT_EQ(missing_per_marker(read_bundled("c3dorg-sample01_Eb015pi.c3d")),
            (std::vector<std::ptrdiff_t>{0, 0, 0, 30, 6, 4,  0, 0, 0, 0,  0,  0,  0,
                                         0, 0, 6, 0,  2, 41, 0, 0, 0, 19, 59, 47, 12}));
  EXPECT_EQ(missing_per_marker(read_bundled("c3dorg-sample03_gait-raw.c3d")),
            (std::vector<std::ptrdiff_t>{0,   28,  0,   0,   0,   16,  1,   28,  0,
                                         12,  0,   0,   16,  142, 142, 142, 142, 142,
                                         142, 142, 142, 142, 142, 142, 142, 142, 142}));
  // sample03: LASI and RASI hold the MANIFEST's longest visible gap (28 frames).
  EXPECT_EQ(missing_per_marker(read_bundled("codamotion_ADemo1_float.c3d")),
            (std::vector<std::ptrdiff_t>{1, 1, 1, 1, 1, 1, 1, 1,  1, 30, 17, 1,
                                         1, 1, 1, 1, 1, 4, 1, 14, 1, 1,  1,  1}));
}

// Same recording in Intel int16, Intel float, MIPS float and DEC int16.
TEST(C3dReader, FourSample01EncodingsAgreeWithinTheScaleStep) {
  const Trial pi = read_bundled("c3dorg-sample01_Eb015pi.c3d");
  const Trial pr = read_bundled("c3dorg-sample01_Eb015pr.c3d");
  const Trial sr = read_bundled("c3dorg-sample01_Eb015sr.c3d");
  const Trial vi = read_bundled("c3dorg-sample01_Eb015vi.c3d");
  const double step = pi.residual_step;
  EXPECT_NEAR(step, 1.0 / 12.0, 1e-7);
  // Same integers, same scale: identical.
  EXPECT_TRUE(testing::matrices_match(pi.positions, vi.positions, 0.0));
  // Same floats in two byte orders: identical.
  EXPECT_TRUE(testing::matrices_match(pr.positions, sr.positions, 0.0));
  // Integer vs float storage: within the integer quantisation (absolute, not relative).
  ASSERT_TRUE(testing::matrices_match(pi.positions, pr.positions, 1e9));  // NaN pattern only
  double worst = 0.0;
  for (std::ptrdiff_t i = 0; i < pi.positions.size(); ++i) {
    const double a = pi.positions.data()[i];
    const double b = pr.positions.data()[i];
    if (!std::isnan(a)) {
      worst = std::max(worst, std::abs(a - b));
    }
  }
  EXPECT_LE(worst, step / 2);  // rounding to the nearest integer step
  EXPECT_TRUE(testing::matrices_match(pi.residuals, pr.residuals, 1e-12));
  EXPECT_EQ(pi.labels, sr.labels);
  EXPECT_EQ(pi.descriptions, vi.descriptions);
  EXPECT_EQ(pi.descriptions.front(), "DIST/LAT FOOT");
}

TEST(C3dReader, CodamotionIntegerAndFloatAgreeWithinTheScaleStep) {
  const Trial real = read_bundled("codamotion_ADemo1_float.c3d");
  const Trial integer = read_bundled("codamotion_ADemo1_integer.c3d");
  ASSERT_TRUE(testing::matrices_match(real.positions, integer.positions, 1e9));
  for (std::ptrdiff_t i = 0; i < real.positions.size(); ++i) {
    if (!std::isnan(real.positions.data()[i])) {
      ASSERT_NEAR(real.positions.data()[i], integer.positions.data()[i], 0.1 / 2);
    }
  }
}

// The -nan file is the complete file with NaN holes; present samples are identical.
TEST(C3dReader, NanHolesLeaveOtherSamplesUntouched) {
  const Trial complete = read_bundled("ktk_derrick_tennis-serve.c3d");
  const Trial holes = read_bundled("ktk_derrick_tennis-serve-nan.c3d");
  ASSERT_EQ(complete.positions.rows(), holes.positions.rows());
  ASSERT_EQ(complete.positions.cols(), holes.positions.cols());
  std::ptrdiff_t holes_seen = 0;
  for (std::ptrdiff_t i = 0; i < holes.positions.size(); ++i) {
    if (std::isnan(holes.positions.data()[i])) {
      ++holes_seen;
    } else {
      ASSERT_EQ(holes.positions.data()[i], complete.positions.data()[i]);
    }
  }
  EXPECT_EQ(holes_seen, 3 * 145);
  EXPECT_EQ(missing_per_marker(holes)[30], 145);
  EXPECT_EQ(holes.labels[30], "Derrick:RSHO");
}

TEST(C3dReader, FallbacksApplyOnlyWhereTheFileIsSilent) {
  ReadOptions options;
  options.fallback_units = "cm";
  options.fallback_rate_hz = 7.0;
  Result<Trial> trial = read_c3d(bundled("ktk_derrick_tennis-serve.c3d"), options);
  ASSERT_TRUE(trial.ok());
  EXPECT_EQ(trial->units, "m");
  EXPECT_EQ(trial->rate_hz, 50.0);
}

// ---------------------------------------------------------------------------------------------
// Frame counts beyond the 16-bit header, built by writing a file and patching parameters.

Trial one_marker_ramp(std::ptrdiff_t frames) {
  Trial trial;
  trial.labels = {"P"};
  trial.units = "mm";
  trial.rate_hz = 1000.0;
  trial.positions.resize(frames, 3);
  for (std::ptrdiff_t f = 0; f < frames; ++f) {
    trial.positions(f, 0) = static_cast<double>(f) + 1.0;
    trial.positions(f, 1) = 2.0;
    trial.positions(f, 2) = 3.0;
  }
  return trial;
}

std::vector<std::uint8_t> encoded(const Trial& trial) {
  Result<std::vector<std::uint8_t>> bytes = encode_c3d(trial, "mem.c3d");
  EXPECT_TRUE(bytes.ok()) << bytes.error().message;
  return bytes.ok() ? std::move(bytes).value() : std::vector<std::uint8_t>{};
}

// Offset of a parameter's first data byte in a file written by encode_c3d.
std::size_t parameter_data(const std::vector<std::uint8_t>& bytes, const char* group,
                           const char* name) {
  const detail::C3dDecoder decoder(bytes, detail::C3dProcessor::intel);
  Result<detail::C3dParameters> parameters = detail::C3dParameters::parse(decoder, 512, "mem");
  EXPECT_TRUE(parameters.ok());
  const detail::C3dParameter* parameter = parameters->find(group, name);
  EXPECT_NE(parameter, nullptr) << group << ":" << name;
  return parameter != nullptr ? parameter->data_offset : 0;
}

// Offset of the first character of a parameter's name (entry layout: name length, group id,
// name, offset to next (2), type, dimension count, dimensions, data).
std::size_t parameter_name(const std::vector<std::uint8_t>& bytes, const char* group,
                           const char* name) {
  const detail::C3dDecoder decoder(bytes, detail::C3dProcessor::intel);
  Result<detail::C3dParameters> parameters = detail::C3dParameters::parse(decoder, 512, "mem");
  const detail::C3dParameter* parameter = parameters->find(group, name);
  return parameter->data_offset - parameter->dimensions.size() - 4 - parameter->name.size();
}

TEST(C3dReader, LongTrialUsesTrialFieldsWhenTheHeaderOverflows) {
  const Trial trial = one_marker_ramp(70000);
  const std::vector<std::uint8_t> bytes = encoded(trial);
  Result<Trial> back = parse_c3d(bytes, "long.c3d");
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->frame_count(), 70000);
  EXPECT_EQ(back->positions(69999, 0), 70000.0);
  EXPECT_EQ(back->first_frame, 1);
}

TEST(C3dReader, FloatPointFramesCountsWhenTrialFieldsAreAbsent) {
  std::vector<std::uint8_t> bytes = encoded(one_marker_ramp(70000));
  // Rename TRIAL:ACTUAL_END_FIELD so only POINT:FRAMES (a float here) can give the count.
  bytes[parameter_name(bytes, "TRIAL", "ACTUAL_END_FIELD")] = 'X';
  Result<Trial> back = parse_c3d(bytes, "long.c3d");
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->frame_count(), 70000);
}

TEST(C3dReader, Int16PointFramesIsReadUnsigned) {
  std::vector<std::uint8_t> bytes = encoded(one_marker_ramp(40000));
  // Make POINT:FRAMES an int16 holding 40000 (negative if read signed) and break the header
  // and TRIAL counts so that only POINT:FRAMES is right.
  const std::size_t frames_data = parameter_data(bytes, "POINT", "FRAMES");
  bytes[frames_data - 2] = 2;  // type int16 (the float had 4 bytes; 2 are now padding)
  detail::set_u16_le(bytes, frames_data, 40000);
  detail::set_u16_le(bytes, 8, 3);  // header last frame 3
  bytes[parameter_name(bytes, "TRIAL", "ACTUAL_END_FIELD")] = 'X';
  Result<Trial> back = parse_c3d(bytes, "u16.c3d");
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->frame_count(), 40000);
  EXPECT_EQ(back->positions(39999, 0), 40000.0);
}

TEST(C3dReader, HeaderCountWinsWhenConsistent) {
  std::vector<std::uint8_t> bytes = encoded(one_marker_ramp(100));
  // A bogus TRIAL range must not override a header that agrees with POINT:FRAMES.
  detail::set_u16_le(bytes, parameter_data(bytes, "TRIAL", "ACTUAL_END_FIELD"), 50);
  Result<Trial> back = parse_c3d(bytes, "h.c3d");
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->frame_count(), 100);
}

// ---------------------------------------------------------------------------------------------
// Bad input: error values naming the file, never a crash or a silent partial read.

void expect_error(const std::vector<std::uint8_t>& bytes, const std::string& fragment) {
  Result<Trial> trial = parse_c3d(bytes, "bad.c3d");
  ASSERT_FALSE(trial.ok()) << "expected an error containing '" << fragment << "'";
  const std::string& message = trial.error().message;
  EXPECT_EQ(message.rfind("bad.c3d: ", 0), 0U) << message;
  EXPECT_NE(message.find(fragment), std::string::npos) << message;
  EXPECT_EQ(message.find('\n'), std::string::npos);
}

TEST(C3dReaderErrors, EmptyTinyAndForeignFiles) {
  expect_error({}, "empty file");
  expect_error(std::vector<std::uint8_t>(100, 0), "too small");
  std::vector<std::uint8_t> text(2048, 'a');
  expect_error(text, "not a C3D file");
}

TEST(C3dReaderErrors, UnsupportedProcessor) {
  std::vector<std::uint8_t> bytes = file_bytes(bundled("c3dorg-sample01_Eb015pr.c3d"));
  bytes[512 + 3] = 83;
  expect_error(bytes, "unsupported processor type 83");
}

TEST(C3dReaderErrors, ParameterSectionPastTheEnd) {
  std::vector<std::uint8_t> bytes = file_bytes(bundled("c3dorg-sample01_Eb015pr.c3d"));
  bytes.resize(5120);
  bytes[0] = 20;
  expect_error(bytes, "truncated parameter section at byte 9728");
}

TEST(C3dReaderErrors, TruncatedDataSection) {
  std::vector<std::uint8_t> bytes = file_bytes(bundled("c3dorg-sample01_Eb015pi.c3d"));
  bytes.resize(bytes.size() / 2);
  expect_error(bytes, "truncated data section: 450 frames");
}

TEST(C3dReaderErrors, ZeroScale) {
  std::vector<std::uint8_t> bytes = encoded(one_marker_ramp(3));
  detail::set_f32_le(bytes, parameter_data(bytes, "POINT", "SCALE"), 0.0F);
  expect_error(bytes, "invalid POINT:SCALE");
}

// Same trial, or an error: a cut file never reads as a shorter trial.
TEST(C3dReaderErrors, TruncationAtManyCutPoints) {
  std::mt19937_64 rng(11);
  for (const char* name : {"c3dorg-sample01_Eb015pi.c3d", "c3dorg-sample01_Eb015sr.c3d",
                           "c3dorg-sample03_gait-raw.c3d", "btk_optitrack_mocap36.c3d",
                           "ktk_derrick_tennis-serve-nan.c3d"}) {
    SCOPED_TRACE(name);
    const std::vector<std::uint8_t> full = file_bytes(bundled(name));
    Result<Trial> reference = parse_c3d(full, name);
    ASSERT_TRUE(reference.ok());
    std::vector<std::size_t> cuts;
    for (std::size_t cut = 0; cut < 6000 && cut < full.size(); cut += 37) cuts.push_back(cut);
    for (std::size_t block = 512; block < full.size(); block += 512 * 17) {
      cuts.push_back(block - 1);
      cuts.push_back(block + 1);
    }
    for (int i = 0; i < 40; ++i) cuts.push_back(rng() % full.size());
    for (std::size_t cut : cuts) {
      const std::vector<std::uint8_t> part(full.begin(), full.begin() + static_cast<long>(cut));
      Result<Trial> trial = parse_c3d(part, name);
      if (trial.ok()) {
        EXPECT_TRUE(testing::matrices_match(trial->positions, reference->positions))
            << "cut at " << cut << " read as a different trial";
      }
    }
  }
}

TEST(C3dReaderErrors, RandomByteFlipsNeverCrash) {
  std::mt19937_64 rng(12345);
  int ok = 0;
  int failed = 0;
  for (const char* name :
       {"c3dorg-sample01_Eb015pr.c3d", "c3dorg-sample01_Eb015vi.c3d", "c3dorg-sample01_Eb015sr.c3d",
        "btk_optitrack_mocap36.c3d", "ktk_derrick_tennis-serve-nan.c3d"}) {
    const std::vector<std::uint8_t> full = file_bytes(bundled(name));
    for (int round = 0; round < 120; ++round) {
      std::vector<std::uint8_t> bytes = full;
      const int flips = 1 + static_cast<int>(rng() % 8);
      for (int i = 0; i < flips; ++i) {
        // Mostly in the header and parameters, where the structure lives.
        const std::size_t limit =
            (rng() % 5 != 0) ? std::min<std::size_t>(6144, bytes.size()) : bytes.size();
        bytes[rng() % limit] ^= static_cast<std::uint8_t>(1U << (rng() % 8));
      }
      Result<Trial> trial = parse_c3d(bytes, name);
      if (trial.ok()) {
        testing::expect_consistent(trial.value());
        ++ok;
      } else {
        EXPECT_EQ(trial.error().message.rfind(std::string(name) + ": ", 0), 0U);
        ++failed;
      }
    }
  }
  EXPECT_GT(ok, 0);
  EXPECT_GT(failed, 0);
}

TEST(C3dReaderErrors, GarbageNeverCrashes) {
  std::mt19937_64 rng(99);
  for (std::size_t size : {1U, 2U, 511U, 512U, 513U, 1024U, 1536U, 4096U, 65536U}) {
    for (int round = 0; round < 30; ++round) {
      std::vector<std::uint8_t> bytes(size);
      for (std::uint8_t& b : bytes) b = static_cast<std::uint8_t>(rng());
      if (size >= 1024 && round % 2 == 0) {
        bytes[0] = 2;     // parameter section in block 2
        bytes[1] = 0x50;  // C3D key
        bytes[512 + 3] = static_cast<std::uint8_t>(84 + rng() % 3);
        bytes[512 + 4] = static_cast<std::uint8_t>(1 + rng() % 20);  // short names
      }
      Result<Trial> trial = parse_c3d(bytes, "garbage.c3d");
      if (trial.ok()) {
        testing::expect_consistent(trial.value());
      }
    }
  }
}

}  // namespace
}  // namespace markerfill::formats
