#include "markerfill/formats/c3d_writer.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "c3d_common.hpp"
#include "c3d_manual_reader.hpp"
#include "markerfill/formats/c3d_reader.hpp"
#include "test_support.hpp"

namespace markerfill::formats {
namespace {

using engine::SampleState;
using testing::bundled;
using testing::matrices_match;

// Trials built without a rate get 100 Hz: a C3D needs one (RefusesATrialWithoutRate).
std::vector<std::uint8_t> encode(Trial trial) {
  if (trial.rate_hz == 0.0) trial.rate_hz = 100.0;
  Result<std::vector<std::uint8_t>> bytes = encode_c3d(trial, "out.c3d");
  EXPECT_TRUE(bytes.ok()) << bytes.error().message;
  return bytes.ok() ? std::move(bytes).value() : std::vector<std::uint8_t>{};
}

Trial decode(const std::vector<std::uint8_t>& bytes) {
  Result<Trial> trial = parse_c3d(bytes, "out.c3d");
  EXPECT_TRUE(trial.ok()) << trial.error().message;
  return trial.ok() ? std::move(trial).value() : Trial{};
}

// What the writer must turn each sample into (see c3d_writer.hpp).
enum class Expect { invalid, modelled, observed };

Expect expected_kind(const Trial& trial, std::ptrdiff_t f, std::ptrdiff_t m) {
  if (!engine::marker_observed(trial.positions, f, m)) return Expect::invalid;
  if (trial.states.empty()) return Expect::observed;
  switch (trial.states[static_cast<std::size_t>(f * trial.marker_count() + m)]) {
    case SampleState::filled:
    case SampleState::coasted:
      return Expect::modelled;
    case SampleState::unfillable:
    case SampleState::missing:
      return Expect::invalid;
    case SampleState::observed:
      break;
  }
  return Expect::observed;
}

void expect_round_trip(const Trial& trial) {
  const Trial back = decode(encode(trial));
  testing::expect_consistent(back);
  EXPECT_EQ(back.labels, trial.labels);
  EXPECT_EQ(back.units, trial.units);
  EXPECT_EQ(back.first_frame, trial.first_frame);
  EXPECT_EQ(back.rate_hz, static_cast<double>(static_cast<float>(trial.rate_hz)));
  EXPECT_EQ(
      back.source_format, "C3D Intel float, POINT:SCALE " + [&] {
        char b[32];
        std::snprintf(b, sizeof b, "%g", -back.residual_step);
        return std::string(b);
      }());
  ASSERT_EQ(back.frame_count(), trial.frame_count());
  ASSERT_EQ(back.marker_count(), trial.marker_count());
  const double step = back.residual_step;
  ASSERT_GT(step, 0.0);
  for (std::ptrdiff_t f = 0; f < trial.frame_count(); ++f) {
    for (std::ptrdiff_t m = 0; m < trial.marker_count(); ++m) {
      const Expect kind = expected_kind(trial, f, m);
      if (kind == Expect::invalid) {
        ASSERT_FALSE(engine::marker_observed(back.positions, f, m)) << f << "," << m;
        ASSERT_TRUE(std::isnan(back.residuals(f, m)));
        continue;
      }
      for (int axis = 0; axis < 3; ++axis) {
        // Stored as 32-bit floats.
        const double original = trial.positions(f, 3 * m + axis);
        ASSERT_EQ(back.positions(f, 3 * m + axis),
                  static_cast<double>(static_cast<float>(original)));
      }
      const double residual = back.residuals(f, m);
      if (kind == Expect::modelled) {
        ASSERT_EQ(residual, 0.0);
        continue;
      }
      const bool known = trial.residuals.size() != 0 && std::isfinite(trial.residuals(f, m)) &&
                         trial.residuals(f, m) >= 0.0;
      if (!known) {
        ASSERT_NEAR(residual, step, 1e-6 * step);  // one residual step
      } else {
        ASSERT_NEAR(residual, trial.residuals(f, m), step / 2 + 1e-6 * step);
      }
    }
  }
}

TEST(C3dWriter, RoundTripsRandomTrials) {
  const std::ptrdiff_t sizes[][2] = {{1, 1}, {1, 7}, {13, 1}, {40, 5}, {257, 3}, {3, 40}, {0, 4}};
  for (std::uint64_t seed = 1; seed <= 6; ++seed) {
    for (const auto& size : sizes) {
      std::mt19937_64 rng(seed * 7919 + static_cast<std::uint64_t>(size[0] * 31 + size[1]));
      testing::RandomTrialSpec spec;
      spec.frames = size[0];
      spec.markers = size[1];
      spec.gap_probability = 0.2;
      spec.states = seed % 2 == 0;
      spec.residuals = seed % 3 != 0;
      SCOPED_TRACE("seed " + std::to_string(seed) + " size " + std::to_string(size[0]) + "x" +
                   std::to_string(size[1]));
      expect_round_trip(testing::random_trial(rng, spec));
    }
  }
}

TEST(C3dWriter, KeepsResidualsExactlyWithTheirOwnStep) {
  Trial trial;
  trial.labels = {"A", "B"};
  trial.units = "mm";
  trial.rate_hz = 100.0;
  trial.positions = engine::FrameMatrix::Constant(3, 6, 12.5);
  trial.residual_step = 0.25;
  trial.residuals.resize(3, 2);
  trial.residuals << 0.0, 0.25, 63.75, 1.0, std::nan(""), 2.5;
  const Trial back = decode(encode(trial));
  EXPECT_EQ(back.residual_step, 0.25);
  EXPECT_EQ(back.residuals(0, 0), 0.0);
  EXPECT_EQ(back.residuals(0, 1), 0.25);
  EXPECT_EQ(back.residuals(1, 0), 63.75);  // residual byte 255
  EXPECT_EQ(back.residuals(1, 1), 1.0);
  EXPECT_EQ(back.residuals(2, 0), 0.25);  // unknown → one step
  EXPECT_EQ(back.residuals(2, 1), 2.5);
}

TEST(C3dWriter, ChoosesAStepThatFitsLargeResiduals) {
  Trial trial;
  trial.labels = {"A"};
  trial.units = "mm";
  trial.positions = engine::FrameMatrix::Constant(2, 3, 5.0);
  trial.residual_step = 0.01;  // 100 / 0.01 does not fit in a byte
  trial.residuals.resize(2, 1);
  trial.residuals << 100.0, 50.0;
  const Trial back = decode(encode(trial));
  EXPECT_NEAR(back.residual_step, 100.0 / 255.0, 1e-6);
  EXPECT_NEAR(back.residuals(0, 0), 100.0, 1e-4);
  EXPECT_NEAR(back.residuals(1, 0), 50.0, back.residual_step / 2 + 1e-6);
}

TEST(C3dWriter, DefaultStepIsATenthOfAMillimetreInTheTrialUnit) {
  Trial trial;
  trial.labels = {"A"};
  trial.rate_hz = 100.0;  // a C3D needs a rate
  trial.units = "m";
  trial.positions = engine::FrameMatrix::Constant(1, 3, 0.5);
  EXPECT_NEAR(decode(encode(trial)).residual_step, 1e-4, 1e-10);
  trial.units = "mm";
  EXPECT_NEAR(decode(encode(trial)).residual_step, 0.1, 1e-8);
}

// Written bytes follow the C3D conventions other readers rely on.
TEST(C3dWriter, WritesTheExpectedHeaderAndParameters) {
  Trial trial;
  trial.labels = {"LASI", "RASI", "SACR"};
  trial.descriptions = {"left", "right", ""};
  trial.units = "mm";
  trial.rate_hz = 120.0;
  trial.first_frame = 5;
  trial.positions = engine::FrameMatrix::Constant(10, 9, 1.0);
  trial.positions(2, 3) = std::nan("");
  const std::vector<std::uint8_t> bytes = encode(trial);
  ASSERT_EQ(bytes.size() % 512, 0U);
  const detail::C3dDecoder decoder(bytes, detail::C3dProcessor::intel);
  EXPECT_EQ(bytes[0], 2);
  EXPECT_EQ(bytes[1], 0x50);
  EXPECT_EQ(decoder.u16(2), 3);     // points
  EXPECT_EQ(decoder.u16(4), 0);     // analog words per frame
  EXPECT_EQ(decoder.u16(6), 5);     // first frame
  EXPECT_EQ(decoder.u16(8), 14);    // last frame
  EXPECT_LT(decoder.f32(12), 0.0);  // float storage
  EXPECT_EQ(decoder.f32(20), 120.0);
  EXPECT_EQ(bytes[512 + 1], 0x50);
  EXPECT_EQ(bytes[512 + 3], 84);  // Intel
  const std::size_t parameter_blocks = bytes[512 + 2];
  EXPECT_EQ(decoder.u16(16), 2 + parameter_blocks);  // data start block

  Result<detail::C3dParameters> parsed = detail::C3dParameters::parse(decoder, 512, "out.c3d");
  ASSERT_TRUE(parsed.ok());
  const detail::C3dParameters& p = parsed.value();
  auto number = [&](const char* group, const char* name) {
    const detail::C3dParameter* parameter = p.find(group, name);
    EXPECT_NE(parameter, nullptr) << group << ":" << name;
    return parameter != nullptr ? p.number(*parameter).value_or(-999.0) : -999.0;
  };
  EXPECT_EQ(number("POINT", "USED"), 3.0);
  EXPECT_LT(number("POINT", "SCALE"), 0.0);
  EXPECT_EQ(number("POINT", "RATE"), 120.0);
  EXPECT_EQ(number("POINT", "FRAMES"), 10.0);
  EXPECT_EQ(number("POINT", "DATA_START"), static_cast<double>(2 + parameter_blocks));
  EXPECT_EQ(number("ANALOG", "USED"), 0.0);
  EXPECT_EQ(p.strings(*p.find("POINT", "LABELS")),
            (std::vector<std::string>{"LASI", "RASI", "SACR"}));
  EXPECT_EQ(p.strings(*p.find("POINT", "DESCRIPTIONS")),
            (std::vector<std::string>{"left", "right", ""}));
  EXPECT_EQ(p.strings(*p.find("POINT", "UNITS")), (std::vector<std::string>{"mm"}));
  EXPECT_EQ(p.unsigned_number(*p.find("TRIAL", "ACTUAL_START_FIELD"), 0), 5.0);
  EXPECT_EQ(p.unsigned_number(*p.find("TRIAL", "ACTUAL_END_FIELD"), 0), 14.0);

  // Missing sample: coordinates 0 and residual word -1.
  const std::size_t data = (decoder.u16(16) - 1U) * 512U;
  const std::size_t sample = data + (2 * 3 + 1) * 16;  // frame 2, marker 1
  EXPECT_EQ(decoder.f32(sample), 0.0);
  EXPECT_EQ(decoder.f32(sample + 12), -1.0);
  // Observed sample without a known residual: one step (residual word 1).
  EXPECT_EQ(decoder.f32(data + 12), 1.0);
}

TEST(C3dWriter, StatesDecideValidity) {
  Trial trial;
  trial.labels = {"A", "B", "C", "D", "E"};
  trial.units = "mm";
  trial.positions = engine::FrameMatrix::Constant(1, 15, 3.0);
  trial.states = {SampleState::observed, SampleState::filled, SampleState::coasted,
                  SampleState::unfillable, SampleState::missing};
  const Trial back = decode(encode(trial));
  EXPECT_GT(back.residuals(0, 0), 0.0);
  EXPECT_EQ(back.residuals(0, 1), 0.0);
  EXPECT_EQ(back.residuals(0, 2), 0.0);
  EXPECT_FALSE(engine::marker_observed(back.positions, 0, 3));
  EXPECT_FALSE(engine::marker_observed(back.positions, 0, 4));
  EXPECT_TRUE(back.states.empty());  // C3D has no sample states
}

// Without a frame rate no C3D is written (its readers divide by POINT:RATE).
TEST(C3dWriter, RefusesATrialWithoutRate) {
  Trial trial;
  trial.labels = {"A"};
  trial.units = "mm";
  trial.positions = engine::FrameMatrix::Constant(2, 3, 1.0);
  const Result<std::vector<std::uint8_t>> bytes = encode_c3d(trial, "out.c3d");
  ASSERT_FALSE(bytes.ok());
  EXPECT_NE(bytes.error().message.find("frame rate is unknown"), std::string::npos);
  trial.rate_hz = 50.0;
  EXPECT_TRUE(encode_c3d(trial, "out.c3d").ok());
}

// A parameter holds at most 255 strings and 32000 bytes of them; the rest go to LABELS2, ...
void expect_label_chunks(const std::vector<std::string>& labels,
                         const std::vector<std::size_t>& expected_counts) {
  Trial trial;
  trial.units = "mm";
  trial.rate_hz = 100.0;  // a C3D needs a rate
  trial.labels = labels;
  trial.positions =
      engine::FrameMatrix::Constant(2, 3 * static_cast<std::ptrdiff_t>(labels.size()), 1.0);
  const std::vector<std::uint8_t> bytes = encode(trial);
  const detail::C3dDecoder decoder(bytes, detail::C3dProcessor::intel);
  Result<detail::C3dParameters> parsed = detail::C3dParameters::parse(decoder, 512, "out.c3d");
  ASSERT_TRUE(parsed.ok());
  for (std::size_t k = 0; k <= expected_counts.size(); ++k) {
    const std::string name = k == 0 ? "LABELS" : "LABELS" + std::to_string(k + 1);
    const detail::C3dParameter* parameter = parsed->find("POINT", name);
    if (k == expected_counts.size()) {
      EXPECT_EQ(parameter, nullptr) << name;
    } else {
      ASSERT_NE(parameter, nullptr) << name;
      EXPECT_EQ(parsed->strings(*parameter).size(), expected_counts[k]) << name;
    }
  }
  EXPECT_EQ(decode(bytes).labels, labels);
}

TEST(C3dWriter, SplitsManyLabelsOverContinuationParameters) {
  std::vector<std::string> labels;
  for (int i = 0; i < 600; ++i) labels.push_back(std::string("M").append(std::to_string(i)));
  expect_label_chunks(labels, {255, 255, 90});
}

TEST(C3dWriter, SplitsLongLabelsByParameterSize) {
  std::vector<std::string> labels;
  for (int i = 0; i < 300; ++i) {
    labels.push_back(std::string("long_").append(std::to_string(i)).append(150, 'x'));
  }
  // Width 158 (longest label): 32000 / 158 = 202 labels per parameter.
  expect_label_chunks(labels, {202, 98});
}

TEST(C3dWriter, RewritesARealFileFaithfully) {
  Result<Trial> original = read_c3d(bundled("c3dorg-sample01_Eb015pr.c3d"));
  ASSERT_TRUE(original.ok());
  const Trial back = decode(encode(original.value()));
  EXPECT_TRUE(matrices_match(back.positions, original->positions, 0.0));
  EXPECT_TRUE(matrices_match(back.residuals, original->residuals, 1e-9));
  EXPECT_EQ(back.labels, original->labels);
  EXPECT_EQ(back.descriptions, original->descriptions);
  EXPECT_EQ(back.rate_hz, original->rate_hz);
  EXPECT_EQ(back.units, original->units);
  EXPECT_FLOAT_EQ(static_cast<float>(back.residual_step),
                  static_cast<float>(original->residual_step));
}

TEST(C3dWriter, WritesAFile) {
  testing::TempDir dir;
  Result<Trial> original = read_c3d(bundled("ktk_derrick_tennis-serve-nan.c3d"));
  ASSERT_TRUE(original.ok());
  const std::filesystem::path path = dir.path() / "copy.c3d";
  const Result<void> written = write_c3d(path, original.value());
  ASSERT_TRUE(written.ok()) << written.error().message;
  Result<Trial> back = read_c3d(path);
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_TRUE(matrices_match(back->positions, original->positions, 0.0));
  EXPECT_EQ(missing_sample_count(back.value()), 145);
}

TEST(C3dWriterErrors, RefusesWhatC3dCannotHold) {
  Trial bad_shape;
  bad_shape.labels = {"A"};
  bad_shape.positions = engine::FrameMatrix::Zero(2, 6);
  Result<std::vector<std::uint8_t>> r1 = encode_c3d(bad_shape, "x.c3d");
  ASSERT_FALSE(r1.ok());
  EXPECT_EQ(r1.error().message.rfind("x.c3d: cannot write C3D: positions have 6 columns", 0), 0U)
      << r1.error().message;

  Trial zero_first;
  zero_first.labels = {"A"};
  zero_first.positions = engine::FrameMatrix::Constant(1, 3, 1.0);
  zero_first.first_frame = 0;
  Result<std::vector<std::uint8_t>> r2 = encode_c3d(zero_first, "x.c3d");
  ASSERT_FALSE(r2.ok());
  EXPECT_NE(r2.error().message.find("start at 1"), std::string::npos);

  Trial long_label;
  long_label.labels = {std::string(256, 'L')};
  long_label.positions = engine::FrameMatrix::Constant(1, 3, 1.0);
  EXPECT_FALSE(encode_c3d(long_label, "x.c3d").ok());

  Trial too_many;
  too_many.labels.assign(32768, "M");
  too_many.positions.resize(0, 3 * 32768);
  Result<std::vector<std::uint8_t>> r3 = encode_c3d(too_many, "x.c3d");
  ASSERT_FALSE(r3.ok());
  EXPECT_NE(r3.error().message.find("32767"), std::string::npos);

  Trial bad_rate;
  bad_rate.labels = {"A"};
  bad_rate.positions = engine::FrameMatrix::Constant(1, 3, 1.0);
  bad_rate.rate_hz = -1.0;
  EXPECT_FALSE(encode_c3d(bad_rate, "x.c3d").ok());
}

TEST(C3dWriterErrors, UnwritablePathIsAnErrorValue) {
  Trial trial;
  trial.labels = {"A"};
  trial.positions = engine::FrameMatrix::Constant(1, 3, 1.0);
  const Result<void> written = write_c3d("/nonexistent_dir_for_markerfill/x.c3d", trial);
  ASSERT_FALSE(written.ok());
  EXPECT_EQ(written.error().message.rfind("/nonexistent_dir_for_markerfill/x.c3d: ", 0), 0U);
}

// --- carry-through of a trial read from a C3D (c3d_writer.hpp) --------------------------------

// The camera-mask byte of a stored 4th word (valid points only).
int camera_mask(const markerfill::testing::ManualC3d& c3d, std::size_t f, std::size_t p) {
  const double word = c3d.point_word(f, p, 3);
  return static_cast<int>(static_cast<std::uint32_t>(word) >> 8);
}

// An Intel float C3D re-encoded as DEC float (no such file is bundled): every float of the
// header (scale, rate, event times), of the parameters and of the data section.
std::vector<std::uint8_t> intel_float_as_dec(std::vector<std::uint8_t> bytes) {
  const markerfill::testing::ManualC3d c3d(bytes);
  EXPECT_TRUE(c3d.ok() && c3d.processor() == 84 && c3d.is_float());
  std::vector<std::uint8_t> copy = bytes;
  const detail::C3dDecoder from(copy, detail::C3dProcessor::intel);
  const detail::C3dEncoder dec(detail::C3dProcessor::dec);
  auto convert = [&](std::size_t at) { dec.f32(bytes, at, static_cast<float>(from.f32(at))); };
  convert(12);
  convert(20);
  for (std::size_t at = 304; at < 376; at += 4) convert(at);
  const std::size_t section = (static_cast<std::size_t>(bytes[0]) - 1) * 512;
  Result<detail::C3dParameters> parameters = detail::C3dParameters::parse(from, section, "x");
  EXPECT_TRUE(parameters.ok());
  for (const detail::C3dParameter& p : parameters.value().all()) {
    if (p.type != detail::C3dType::real) continue;
    for (std::size_t i = 0; i < p.element_count; ++i) convert(p.data_offset + 4 * i);
  }
  for (std::size_t at = c3d.data_start(); at < c3d.data_end(); at += 4) convert(at);
  bytes[section + 3] = 85;
  return bytes;
}

TEST(C3dWriterCarryThrough, WritesEditsInTheFilesOwnStorage) {
  for (const char* name :
       {"c3dorg-sample01_Eb015pi.c3d", "c3dorg-sample01_Eb015pr.c3d", "c3dorg-sample01_Eb015sr.c3d",
        "c3dorg-sample01_Eb015vi.c3d", "codamotion_ADemo1_float.c3d",
        "codamotion_ADemo1_integer.c3d", "DEC float"}) {
    SCOPED_TRACE(name);
    const std::string dec = "DEC float";
    Result<Trial> read = name == dec ? parse_c3d(intel_float_as_dec(testing::file_bytes(
                                                     bundled("c3dorg-sample01_Eb015pr.c3d"))),
                                                 name)
                                     : read_c3d(bundled(name));
    ASSERT_TRUE(read.ok());
    if (name == dec) {
      EXPECT_EQ(read->source_format.substr(0, 13), "C3D DEC float");
      Result<Trial> intel = read_c3d(bundled("c3dorg-sample01_Eb015pr.c3d"));
      EXPECT_TRUE(matrices_match(read->positions, intel->positions));
    }
    Trial trial = std::move(read).value();
    ASSERT_TRUE(trial.c3d_source);
    const markerfill::testing::ManualC3d before(*trial.c3d_source);
    ASSERT_TRUE(before.ok());
    const Trial original = trial;
    const std::ptrdiff_t frames = trial.frame_count();
    const std::ptrdiff_t markers = trial.marker_count();
    const double scale = std::abs(before.scale());  // int16 quantum, or the residual step
    trial.states.assign(static_cast<std::size_t>(frames * markers), SampleState::observed);

    // Fill every missing sample with multiples of the quantum (exact in either storage).
    std::vector<std::pair<std::ptrdiff_t, std::ptrdiff_t>> observed;
    std::size_t filled = 0;
    for (std::ptrdiff_t f = 0; f < frames; ++f) {
      for (std::ptrdiff_t m = 0; m < markers; ++m) {
        if (engine::marker_observed(trial.positions, f, m)) {
          if (observed.size() < 3 && m == static_cast<std::ptrdiff_t>(observed.size())) {
            observed.emplace_back(f, m);
          }
          continue;
        }
        for (std::ptrdiff_t axis = 0; axis < 3; ++axis) {
          trial.positions(f, 3 * m + axis) = static_cast<double>(7 * (m + 1) + axis) * scale;
        }
        trial.states[static_cast<std::size_t>(f * markers + m)] = SampleState::filled;
        ++filled;
      }
    }
    ASSERT_GT(filled, 0U);
    ASSERT_EQ(observed.size(), 3U);
    const auto [f0, m0] = observed[0];  // moved
    const auto [f1, m1] = observed[1];  // deleted
    const auto [f2, m2] = observed[2];  // new residual
    trial.positions(f0, 3 * m0) += 3 * scale;
    trial.positions.block(f1, 3 * m1, 1, 3).setConstant(std::nan(""));
    trial.residuals(f2, m2) = 2 * scale;

    const std::vector<std::uint8_t> bytes = encode(trial);
    const markerfill::testing::ManualC3d after(bytes);
    ASSERT_TRUE(after.ok());
    ASSERT_EQ(bytes.size(), trial.c3d_source->size());
    EXPECT_EQ(after.parameter_section(), before.parameter_section());
    EXPECT_EQ(after.analog_block(), before.analog_block());
    const Trial back = decode(bytes);
    EXPECT_EQ(back.source_format, original.source_format);
    const double tolerance = before.is_float() ? 1e-6 : 1e-9;
    for (std::ptrdiff_t f = 0; f < frames; ++f) {
      for (std::ptrdiff_t m = 0; m < markers; ++m) {
        const auto uf = static_cast<std::size_t>(f);
        const auto um = static_cast<std::size_t>(m);
        const std::size_t at = before.point_offset(uf, um);
        const bool same_bytes =
            std::equal(bytes.begin() + static_cast<std::ptrdiff_t>(at),
                       bytes.begin() + static_cast<std::ptrdiff_t>(at + 4 * before.word_bytes()),
                       before.bytes().begin() + static_cast<std::ptrdiff_t>(at));
        const bool is_filled =
            trial.states[static_cast<std::size_t>(f * markers + m)] == SampleState::filled;
        const bool edited = (f == f0 && m == m0) || (f == f1 && m == m1) || (f == f2 && m == m2);
        if (!is_filled && !edited) {
          ASSERT_TRUE(same_bytes) << f << "," << m;
          continue;
        }
        if (f == f1 && m == m1) {
          EXPECT_FALSE(engine::marker_observed(back.positions, f, m));
          EXPECT_EQ(after.point_word(uf, um, 3), -1.0);
          continue;
        }
        for (std::ptrdiff_t c = 3 * m; c < 3 * m + 3; ++c) {
          EXPECT_NEAR(back.positions(f, c), trial.positions(f, c),
                      tolerance * std::max(1.0, std::abs(trial.positions(f, c))))
              << f << "," << m;
        }
        if (is_filled) {
          EXPECT_EQ(after.point_word(uf, um, 3), 0.0) << f << "," << m;
          EXPECT_EQ(back.residuals(f, m), 0.0);
        } else {
          EXPECT_EQ(camera_mask(after, uf, um), camera_mask(before, uf, um));
          EXPECT_NEAR(back.residuals(f, m), trial.residuals(f, m), 1e-9);
        }
      }
    }
    const std::vector<engine::SampleState> states = states_from_residuals(back);
    ASSERT_EQ(states.size(), trial.states.size());
    for (std::size_t i = 0; i < states.size(); ++i) {
      if (trial.states[i] == SampleState::filled) {
        EXPECT_EQ(states[i], SampleState::filled) << i;
      }
    }
  }
}

TEST(C3dWriterCarryThrough, UnchangedTrialIsTheFileItself) {
  for (const char* name : {"c3dorg-sample01_Eb015sr.c3d", "codamotion_ADemo1_integer.c3d",
                           "btk_optitrack_mocap36.c3d"}) {
    Result<Trial> read = read_c3d(bundled(name));
    ASSERT_TRUE(read.ok());
    EXPECT_EQ(encode(read.value()), testing::file_bytes(bundled(name))) << name;
  }
}

TEST(C3dWriterCarryThrough, AppendedMarkersWidenEveryFrame) {
  for (const char* name : {"c3dorg-sample01_Eb015pi.c3d", "c3dorg-sample01_Eb015sr.c3d",
                           "c3dorg-sample01_Eb015vi.c3d", "codamotion_ADemo1_float.c3d"}) {
    SCOPED_TRACE(name);
    Result<Trial> read = read_c3d(bundled(name));
    ASSERT_TRUE(read.ok());
    const Trial original = std::move(read).value();
    const markerfill::testing::ManualC3d before(*original.c3d_source);
    const double scale = std::abs(before.scale());
    const std::ptrdiff_t frames = original.frame_count();
    const std::ptrdiff_t markers = original.marker_count();
    Trial trial = original;
    trial.labels.push_back("VIRTUAL_A");
    trial.labels.push_back("VIRTUAL_B");
    if (!trial.descriptions.empty()) {
      trial.descriptions.push_back("added");
      trial.descriptions.push_back("");
    }
    trial.positions.conservativeResize(Eigen::NoChange, 3 * (markers + 2));
    trial.residuals.conservativeResize(Eigen::NoChange, markers + 2);
    for (std::ptrdiff_t f = 0; f < frames; ++f) {
      for (std::ptrdiff_t c = 0; c < 6; ++c) {
        trial.positions(f, 3 * markers + c) =
            (f % 3 == 0 && c >= 3) ? std::nan("") : static_cast<double>(f + 10 * c + 1) * scale;
      }
      trial.residuals(f, markers) = scale;
      trial.residuals(f, markers + 1) = std::nan("");
    }
    trial.states.assign(static_cast<std::size_t>(frames * (markers + 2)), SampleState::observed);
    for (std::ptrdiff_t f = 0; f < frames; ++f) {
      trial.states[static_cast<std::size_t>(f * (markers + 2) + markers + 1)] = SampleState::filled;
    }

    const std::vector<std::uint8_t> bytes = encode(trial);
    const markerfill::testing::ManualC3d after(bytes);
    ASSERT_TRUE(after.ok());
    EXPECT_EQ(after.points(), static_cast<std::size_t>(markers + 2));
    EXPECT_EQ(after.frames(), before.frames());
    EXPECT_EQ(after.processor(), before.processor());
    EXPECT_EQ(after.is_float(), before.is_float());
    EXPECT_EQ(after.analog_block(), before.analog_block());
    EXPECT_EQ(after.parameter_number("POINT", "USED"), static_cast<double>(markers + 2));
    EXPECT_TRUE(std::equal(bytes.begin() + 4, bytes.begin() + 16,
                           before.bytes().begin() + 4));  // header words 3-8
    for (std::size_t f = 0; f < after.frames(); ++f) {
      ASSERT_TRUE(std::equal(
          bytes.begin() + static_cast<std::ptrdiff_t>(after.point_offset(f, 0)),
          bytes.begin() + static_cast<std::ptrdiff_t>(after.point_offset(f, before.points())),
          before.bytes().begin() + static_cast<std::ptrdiff_t>(before.point_offset(f, 0))))
          << "frame " << f;
    }
    Result<C3dContents> old_contents = c3d_contents(*original.c3d_source, name);
    Result<C3dContents> new_contents = c3d_contents(bytes, name);
    ASSERT_TRUE(old_contents.ok());
    ASSERT_TRUE(new_contents.ok()) << new_contents.error().message;
    EXPECT_TRUE(matrices_match(new_contents->analog, old_contents->analog));
    EXPECT_EQ(new_contents->analog_labels, old_contents->analog_labels);
    EXPECT_EQ(new_contents->events.size(), old_contents->events.size());

    const Trial back = decode(bytes);
    EXPECT_EQ(back.labels, trial.labels);
    if (!trial.descriptions.empty()) {
      EXPECT_EQ(back.descriptions, trial.descriptions);
    }
    EXPECT_EQ(back.first_frame, original.first_frame);
    EXPECT_TRUE(matrices_match(back.positions.leftCols(3 * markers), original.positions));
    const double tolerance = before.is_float() ? 1e-6 : 1e-9;
    for (std::ptrdiff_t f = 0; f < frames; ++f) {
      for (std::ptrdiff_t c = 3 * markers; c < 3 * markers + 6; ++c) {
        if (std::isnan(trial.positions(f, c))) {
          EXPECT_TRUE(std::isnan(back.positions(f, c)));
        } else {
          EXPECT_NEAR(back.positions(f, c), trial.positions(f, c),
                      tolerance * std::abs(trial.positions(f, c)));
        }
      }
      EXPECT_NEAR(back.residuals(f, markers), scale, 1e-9);
      if (f % 3 != 0) {
        EXPECT_EQ(back.residuals(f, markers + 1), 0.0);
      }
    }
    // A second write of what was read back is the same file.
    EXPECT_EQ(encode(back), bytes);
  }
}

TEST(C3dWriterCarryThrough, AnotherMarkerSetGetsTheMinimalFile) {
  Result<Trial> read = read_c3d(bundled("c3dorg-sample01_Eb015pi.c3d"));
  ASSERT_TRUE(read.ok());
  Trial trial = std::move(read).value();
  trial.labels.pop_back();
  trial.descriptions.pop_back();
  trial.positions.conservativeResize(Eigen::NoChange, trial.positions.cols() - 3);
  trial.residuals.conservativeResize(Eigen::NoChange, trial.residuals.cols() - 1);
  const markerfill::testing::ManualC3d written(encode(trial));
  ASSERT_TRUE(written.ok());
  EXPECT_EQ(written.processor(), 84);
  EXPECT_TRUE(written.is_float());
  EXPECT_EQ(written.analog_words(), 0U);
  EXPECT_EQ(written.points(), static_cast<std::size_t>(trial.marker_count()));
}

TEST(C3dWriterCarryThrough, RefusesAFilledValueOutsideTheInt16Range) {
  Result<Trial> read = read_c3d(bundled("c3dorg-sample01_Eb015vi.c3d"));
  ASSERT_TRUE(read.ok());
  Trial trial = std::move(read).value();
  trial.positions(0, 0) = 1e9;
  const Result<std::vector<std::uint8_t>> bytes = encode_c3d(trial, "out.c3d");
  ASSERT_FALSE(bytes.ok());
  EXPECT_NE(bytes.error().message.find("does not fit"), std::string::npos) << bytes.error().message;
}

}  // namespace
}  // namespace markerfill::formats
