#include "markerfill/formats/csv.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <random>
#include <string>

#include "markerfill/formats/c3d_reader.hpp"
#include "test_support.hpp"

namespace markerfill::formats {
namespace {

using engine::SampleState;
using testing::bundled;
using testing::matrices_match;

#if defined(__SANITIZE_ADDRESS__)
constexpr bool kSanitized = true;
#else
constexpr bool kSanitized = false;
#endif

Result<Trial> parse(const std::string& text, const ReadOptions& options = {}) {
  return parse_csv(text, "t.csv", options);
}

// Golden values: shape, rate and missing count from the MANIFEST; spot coordinates copied from
// the text of mogapfill_gait-raw.csv (first and last rows).
TEST(CsvReader, ReadsTheHeaderlessMoGapFillFile) {
  Result<Trial> read = read_csv(bundled("mogapfill_gait-raw.csv"));
  ASSERT_TRUE(read.ok()) << read.error().message;
  const Trial& trial = read.value();
  testing::expect_consistent(trial);
  EXPECT_EQ(trial.frame_count(), 142);
  EXPECT_EQ(trial.marker_count(), 13);
  EXPECT_EQ(trial.labels.front(), "M1");
  EXPECT_EQ(trial.labels.back(), "M13");
  EXPECT_EQ(trial.rate_hz, 0.0);
  EXPECT_EQ(trial.units, "");
  EXPECT_EQ(trial.first_frame, 1);
  EXPECT_EQ(missing_sample_count(trial), 101);
  EXPECT_EQ(trial.source_format, "CSV without header (3 columns per marker)");
  EXPECT_EQ(trial.positions(0, 0), -479.801);
  EXPECT_EQ(trial.positions(0, 1), 525.846);
  EXPECT_EQ(trial.positions(0, 2), 953.93);
  EXPECT_EQ(trial.positions(141, 0), 3215.47);
  EXPECT_FALSE(engine::marker_observed(trial.positions, 141, 1));
  EXPECT_EQ(trial.positions(141, 33), 3348.77);
  EXPECT_EQ(trial.positions(141, 35), 107.104);
  EXPECT_FALSE(engine::marker_observed(trial.positions, 141, 12));
}

TEST(CsvReader, FallbacksGiveUnitsAndRate) {
  ReadOptions options;
  options.fallback_units = "mm";
  options.fallback_rate_hz = 50.0;
  Result<Trial> trial = read_csv(bundled("mogapfill_gait-raw.csv"), options);
  ASSERT_TRUE(trial.ok());
  EXPECT_EQ(trial->units, "mm");
  EXPECT_EQ(trial->rate_hz, 50.0);
}

// The unit goes out in a "# units:" comment line and comes back from it, over any fallback: a
// metre trial written as CSV reads back in metres (not as millimetres 1000x too small).
TEST(CsvUnits, TheStatedUnitRoundTripsAndWinsOverTheFallback) {
  const Result<Trial> c3d = read_c3d(bundled("ktk_derrick_tennis-serve-nan.c3d"));
  ASSERT_TRUE(c3d.ok());
  ASSERT_EQ(c3d->units, "m");
  const Result<std::string> text = encode_csv(*c3d, "t.csv");
  ASSERT_TRUE(text.ok());
  EXPECT_EQ(text->rfind("# units: m\nframe,time,", 0), 0U) << text->substr(0, 40);
  ReadOptions options;
  options.fallback_units = "mm";
  const Result<Trial> back = parse(*text, options);
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->units, "m");
  EXPECT_TRUE(matrices_match(back->positions, c3d->positions));
  // Without a stated unit nothing is written and the fallback applies, as before.
  Trial unitless = *c3d;
  unitless.units.clear();
  const Result<std::string> plain = encode_csv(unitless, "t.csv");
  ASSERT_TRUE(plain.ok());
  EXPECT_EQ(plain->rfind("frame,time,", 0), 0U);
  EXPECT_EQ(parse(*plain, options)->units, "mm");
  // Other comment lines before the header are skipped; the key is case-insensitive.
  const Result<Trial> commented = parse("# exported by hand\n#Units:  cm \nA_x,A_y,A_z\n1,2,3\n");
  ASSERT_TRUE(commented.ok()) << commented.error().message;
  EXPECT_EQ(commented->units, "cm");
  EXPECT_EQ(commented->frame_count(), 1);
}

// MANIFEST: the CSV holds the 13 visible markers of sample03, equal to < 0.006 mm with the
// same gap pattern.
TEST(CsvReader, MoGapFillCsvMatchesTheC3dItCameFrom) {
  Result<Trial> csv = read_csv(bundled("mogapfill_gait-raw.csv"));
  Result<Trial> c3d = read_c3d(bundled("c3dorg-sample03_gait-raw.c3d"));
  ASSERT_TRUE(csv.ok() && c3d.ok());
  const engine::FrameMatrix visible = c3d->positions.leftCols(39);
  ASSERT_TRUE(matrices_match(csv->positions, visible, 1e9));  // NaN pattern
  for (std::ptrdiff_t i = 0; i < visible.size(); ++i) {
    if (!std::isnan(visible.data()[i])) {
      ASSERT_NEAR(csv->positions.data()[i], visible.data()[i], 0.006) << i;
    }
  }
}

TEST(CsvReader, ReadsHeaderWithFrameTimeStateAndSd) {
  const std::string text =
      "frame,time,LASI_x,LASI_y,LASI_z,R.Knee_x,R.Knee_y,R.Knee_z,LASI_state,R.Knee_state,LASI_sd,"
      "R.Knee_sd\n"
      "7,0.00,1,2,3,4,5,6,observed,filled,NaN,0.5\n"
      "8,0.01,,NaN,3,4,5,6,unfillable,coasted,,0.25\n"
      "9,0.02,1,2,3,4,5,6,missing,observed,nan,NaN\n";
  Result<Trial> trial = parse(text);
  ASSERT_TRUE(trial.ok()) << trial.error().message;
  EXPECT_EQ(trial->labels, (std::vector<std::string>{"LASI", "R.Knee"}));
  EXPECT_EQ(trial->first_frame, 7);
  EXPECT_EQ(trial->rate_hz, 100.0);
  EXPECT_EQ(trial->states, (std::vector<SampleState>{SampleState::observed, SampleState::filled,
                                                     SampleState::unfillable, SampleState::coasted,
                                                     SampleState::missing, SampleState::observed}));
  ASSERT_EQ(trial->sd.rows(), 3);
  EXPECT_TRUE(std::isnan(trial->sd(0, 0)));
  EXPECT_EQ(trial->sd(1, 1), 0.25);
  EXPECT_FALSE(engine::marker_observed(trial->positions, 1, 0));
  EXPECT_TRUE(std::isnan(trial->positions(1, 2)));  // whole sample missing
  EXPECT_EQ(trial->positions(2, 5), 6.0);
  EXPECT_EQ(trial->source_format, "CSV with header");
}

TEST(CsvReader, FrameAndTimeColumnsAreOptional) {
  Result<Trial> bare = parse("A_x,A_y,A_z\n1,2,3\n4,5,6\n");
  ASSERT_TRUE(bare.ok()) << bare.error().message;
  EXPECT_EQ(bare->first_frame, 1);
  EXPECT_EQ(bare->rate_hz, 0.0);
  EXPECT_EQ(bare->positions(1, 0), 4.0);
  Result<Trial> quoted = parse("\"Time\",\"A_X\",\"A_Y\",\"A_Z\"\r\n0,1,2,3\r\n0.5,1,2,3\r\n");
  ASSERT_TRUE(quoted.ok()) << quoted.error().message;
  EXPECT_EQ(quoted->rate_hz, 2.0);
  EXPECT_EQ(quoted->labels, std::vector<std::string>{"A"});
}

TEST(CsvReader, NonUniformTimeLeavesTheRateUnknown) {
  Result<Trial> trial = parse("time,A_x,A_y,A_z\n0,1,2,3\n0.1,1,2,3\n0.5,1,2,3\n");
  ASSERT_TRUE(trial.ok());
  EXPECT_EQ(trial->rate_hz, 0.0);
  EXPECT_EQ(trial->source_format, "CSV with header (time column not uniform)");
}

void expect_error(const std::string& text, const std::string& fragment) {
  Result<Trial> trial = parse(text);
  ASSERT_FALSE(trial.ok()) << "expected an error containing '" << fragment << "'";
  const std::string& message = trial.error().message;
  EXPECT_EQ(message.rfind("t.csv: ", 0), 0U) << message;
  EXPECT_NE(message.find(fragment), std::string::npos) << message;
  EXPECT_EQ(message.find('\n'), std::string::npos);
}

TEST(CsvReaderErrors, NameTheProblem) {
  expect_error("", "empty file");
  expect_error("\n \n", "empty file");
  expect_error("1,2,3,4\n", "needs 3 columns per marker, found 4");
  expect_error("1,2,3\n1,2\n", "line 2: expected 3 fields, found 2");
  expect_error("1,2,3\n1,2,x\n", "line 2: field 3 is not a number: 'x'");
  expect_error("A_x,A_y,A_z\n1,2,3,4\n", "expected 3 fields, found 4");
  expect_error("A_x,A_y,B_z\n", "must be followed by 'A_y' and 'A_z'");
  expect_error("A_x,A_y\n", "must be followed by");
  expect_error("A_x,A_y,A_z,speed\n", "unexpected column 4 'speed'");
  expect_error("A_x,A_y,A_z,B_state\n", "'B_state' has no matching _x/_y/_z columns");
  expect_error("A_x,A_y,A_z,B_x,B_y,B_z,A_sd\n", "marker 'B' has no _sd column");
  expect_error("A_x,A_y,A_z,A_state\n1,2,3,guessed\n", "is not a sample state: 'guessed'");
  expect_error("A_x,A_y,A_z,A_sd\n1,2,3,wide\n", "field 4 is not a number");
  expect_error("frame,A_x,A_y,A_z\n1.5,1,2,3\n", "frame is not an integer");
  expect_error("time,A_x,A_y,A_z\nnoon,1,2,3\n", "time is not a number");
}

TEST(CsvReader, ToleratesATrailingCommaAndBlankLines) {
  Result<Trial> trial = parse("A_x,A_y,A_z\n\n1,2,3,\n\n4,5,6\n\n");
  ASSERT_TRUE(trial.ok()) << trial.error().message;
  EXPECT_EQ(trial->frame_count(), 2);
}

// ---------------------------------------------------------------------------------------------

TEST(CsvWriter, WritesColumnsInOrderWithStatesAndSdLast) {
  Trial trial;
  trial.labels = {"A", "B"};
  trial.rate_hz = 4.0;
  trial.first_frame = 3;
  trial.positions.resize(2, 6);
  trial.positions << 0.1, 2, 3, 4, 5, 6, 1, std::nan(""), 3, -4.5, 5, 6;
  trial.states = {SampleState::observed, SampleState::filled, SampleState::unfillable,
                  SampleState::coasted};
  trial.sd.resize(2, 2);
  trial.sd << std::nan(""), 0.5, std::nan(""), 1.25;
  Result<std::string> text = encode_csv(trial, "o.csv");
  ASSERT_TRUE(text.ok()) << text.error().message;
  EXPECT_EQ(text.value(),
            "frame,time,A_x,A_y,A_z,B_x,B_y,B_z,A_state,B_state,A_sd,B_sd\n"
            "3,0,0.1,2,3,4,5,6,observed,filled,NaN,0.5\n"
            "4,0.25,NaN,NaN,NaN,-4.5,5,6,unfillable,coasted,NaN,1.25\n");
}

// A file written as its frames arrive (record): header, then rows in pieces of any size,
// is byte for byte the file encode_csv writes of the whole.
TEST(CsvWriter, HeaderAndRowsInPiecesEqualTheWholeEncoding) {
  std::mt19937 rng(19);
  for (int round = 0; round < 20; ++round) {
    Trial trial;
    const std::ptrdiff_t markers = 1 + static_cast<std::ptrdiff_t>(rng() % 4);
    const std::ptrdiff_t frames = static_cast<std::ptrdiff_t>(rng() % 40);
    for (std::ptrdiff_t m = 0; m < markers; ++m) {
      trial.labels.emplace_back(1, static_cast<char>('A' + m));
    }
    trial.rate_hz = round % 3 == 0 ? 0.0 : 120.0;
    trial.units = "mm";
    trial.first_frame = static_cast<std::int64_t>(rng() % 1000);
    std::uniform_real_distribution<double> value(-2000.0, 2000.0);
    trial.positions.resize(frames, 3 * markers);
    for (std::ptrdiff_t f = 0; f < frames; ++f) {
      for (std::ptrdiff_t c = 0; c < 3 * markers; ++c) {
        trial.positions(f, c) = rng() % 7 == 0 ? std::nan("") : value(rng);
      }
    }
    const auto count = static_cast<std::size_t>(frames * markers);
    for (std::size_t i = 0; i < count; ++i) {
      trial.states.push_back(rng() % 2 == 0 ? SampleState::observed : SampleState::filled);
      trial.predictors.push_back(static_cast<std::uint8_t>(rng() % 2));
    }
    trial.sd.setConstant(frames, markers, 0.5);
    Result<std::string> whole = encode_csv(trial, "w.csv");
    ASSERT_TRUE(whole.ok()) << whole.error().message;
    Result<std::string> pieces = encode_csv_header(trial, "w.csv");
    ASSERT_TRUE(pieces.ok()) << pieces.error().message;
    for (std::ptrdiff_t begin = 0; begin < frames;) {
      const std::ptrdiff_t n = std::min<std::ptrdiff_t>(frames - begin, 1 + rng() % 9);
      Trial part = trial;
      part.positions = trial.positions.middleRows(begin, n);
      part.sd = trial.sd.middleRows(begin, n);
      const auto first = static_cast<std::ptrdiff_t>(begin * markers);
      part.states.assign(trial.states.begin() + first, trial.states.begin() + first + n * markers);
      part.predictors.assign(trial.predictors.begin() + first,
                             trial.predictors.begin() + first + n * markers);
      encode_csv_rows(part, begin, pieces.value());
      begin += n;
    }
    EXPECT_EQ(pieces.value(), whole.value()) << "round " << round;
  }
}

// The predictor column names what filled each sample; it reads back to the same bits, and
// files without it (written before it existed) still read, with no predictors.
TEST(CsvWriter, WritesAndReadsThePredictorColumn) {
  Trial trial;
  trial.labels = {"A", "B"};
  trial.positions = engine::FrameMatrix::Constant(3, 6, 1.5);
  trial.states = {SampleState::observed, SampleState::filled, SampleState::filled,
                  SampleState::filled,   SampleState::filled, SampleState::observed};
  trial.predictors = {
      engine::predictor_none,       engine::predictor_subspace,
      engine::predictor_relational, engine::predictor_subspace | engine::predictor_relational,
      engine::predictor_spline,     engine::predictor_none};
  Result<std::string> text = encode_csv(trial, "p.csv");
  ASSERT_TRUE(text.ok()) << text.error().message;
  EXPECT_EQ(text.value(),
            "frame,A_x,A_y,A_z,B_x,B_y,B_z,A_state,B_state,A_predictor,B_predictor\n"
            "1,1.5,1.5,1.5,1.5,1.5,1.5,observed,filled,,subspace\n"
            "2,1.5,1.5,1.5,1.5,1.5,1.5,filled,filled,relational,subspace+relational\n"
            "3,1.5,1.5,1.5,1.5,1.5,1.5,filled,observed,spline,\n");
  Result<Trial> back = parse(text.value());
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->predictors, trial.predictors);
  EXPECT_EQ(back->states, trial.states);

  Result<Trial> old = parse("frame,A_x,A_y,A_z,A_state\n1,1,2,3,observed\n");
  ASSERT_TRUE(old.ok()) << old.error().message;
  EXPECT_TRUE(old->predictors.empty());
  EXPECT_FALSE(parse("frame,A_x,A_y,A_z,A_predictor\n1,1,2,3,kalman\n").ok());
}

TEST(CsvWriter, OmitsTimeWhenTheRateIsUnknown) {
  Trial trial;
  trial.labels = {"A"};
  trial.positions = engine::FrameMatrix::Constant(1, 3, 2.0);
  Result<std::string> text = encode_csv(trial, "o.csv");
  ASSERT_TRUE(text.ok());
  EXPECT_EQ(text.value(), "frame,A_x,A_y,A_z\n1,2,2,2\n");
}

TEST(CsvWriter, RoundTripsRandomTrialsWithStatesAndSd) {
  const std::ptrdiff_t sizes[][2] = {{1, 1}, {1, 8}, {25, 1}, {80, 7}, {0, 2}};
  for (std::uint64_t seed = 1; seed <= 6; ++seed) {
    for (const auto& size : sizes) {
      std::mt19937_64 rng(seed * 15485863 + static_cast<std::uint64_t>(size[0] * 17 + size[1]));
      testing::RandomTrialSpec spec;
      spec.frames = size[0];
      spec.markers = size[1];
      spec.gap_probability = 0.3;
      spec.states = seed % 2 == 1;
      spec.sd = seed % 3 != 0;
      const Trial trial = testing::random_trial(rng, spec);
      SCOPED_TRACE("seed " + std::to_string(seed));
      Result<std::string> text = encode_csv(trial, "r.csv");
      ASSERT_TRUE(text.ok()) << text.error().message;
      ReadOptions options;
      options.fallback_units = trial.units;
      Result<Trial> back = parse_csv(text.value(), "r.csv", options);
      ASSERT_TRUE(back.ok()) << back.error().message;
      EXPECT_TRUE(matrices_match(back->positions, trial.positions, 0.0));
      EXPECT_EQ(back->labels, trial.labels);
      EXPECT_EQ(back->states, trial.states);
      EXPECT_EQ(back->sd.size() != 0, trial.sd.size() != 0);
      if (trial.sd.size() != 0) {
        EXPECT_TRUE(matrices_match(back->sd, trial.sd, 0.0));
      }
      EXPECT_EQ(back->units, trial.units);
      if (trial.frame_count() >= 2) {
        EXPECT_NEAR(back->rate_hz, trial.rate_hz, 1e-9 * trial.rate_hz);
      }
      if (trial.frame_count() >= 1) {
        EXPECT_EQ(back->first_frame, trial.first_frame);
      }
    }
  }
}

TEST(CsvWriterErrors, RefusesLabelsThatWouldBreakTheColumns) {
  Trial trial;
  trial.positions = engine::FrameMatrix::Constant(1, 3, 1.0);
  for (const char* label : {"", "a,b", "quo\"te", " padded", "line\nbreak"}) {
    trial.labels = {label};
    EXPECT_FALSE(encode_csv(trial, "x.csv").ok()) << label;
  }
  trial.labels = {"A", "B"};
  EXPECT_FALSE(encode_csv(trial, "x.csv").ok());
}

TEST(CsvWriter, WritesAFileThatReadsBack) {
  testing::TempDir dir;
  Result<Trial> original = read_csv(bundled("mogapfill_gait-raw.csv"));
  ASSERT_TRUE(original.ok());
  const std::filesystem::path path = dir.path() / "copy.csv";
  ASSERT_TRUE(write_csv(path, original.value()).ok());
  Result<Trial> back = read_csv(path);
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_TRUE(matrices_match(back->positions, original->positions, 0.0));
  EXPECT_EQ(back->labels, original->labels);
  EXPECT_EQ(back->source_format, "CSV with header");
}

// Law: the file write_csv streams (rows encoded in chunks, by two threads from 2 000 frames)
// holds exactly encode_csv's text, for lengths around the chunk and thread thresholds.
TEST(CsvWriter, StreamedFileEqualsTheEncodedText) {
  testing::TempDir dir;
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> coordinate(-2000.0, 2000.0);
  for (std::ptrdiff_t frames : {0, 1, 255, 256, 257, 1999, 2000, 2001, 4097}) {
    Trial trial;
    trial.rate_hz = 120.0;
    trial.labels = {"A", "B", "C"};
    trial.positions.resize(frames, 9);
    for (std::ptrdiff_t i = 0; i < trial.positions.size(); ++i) {
      trial.positions.data()[i] = coordinate(rng);
    }
    trial.states.assign(static_cast<std::size_t>(frames * 3), SampleState::observed);
    trial.sd = engine::FrameMatrix::Constant(frames, 3, std::nan(""));
    if (frames > 3) {
      trial.positions.row(frames / 2).head<3>().setConstant(std::nan(""));
      trial.states[static_cast<std::size_t>(frames / 2 * 3)] = SampleState::unfillable;
      trial.sd(frames - 1, 2) = 0.75;
    }
    const std::filesystem::path path = dir.path() / "streamed.csv";
    ASSERT_TRUE(write_csv(path, trial).ok()) << frames;
    const Result<std::string> text = encode_csv(trial, "streamed.csv");
    ASSERT_TRUE(text.ok());
    EXPECT_EQ(testing::file_text(path), text.value()) << frames << " frames";
  }
}

// A write that cannot happen is an error and leaves no file behind, partial or complete.
TEST(CsvWriter, UnwritablePathIsAnErrorAndLeavesNoFile) {
  testing::TempDir dir;
  Trial trial;
  trial.labels = {"A"};
  trial.positions = engine::FrameMatrix::Constant(3000, 3, 1.0);
  const std::filesystem::path path = dir.path() / "missing-folder" / "out.csv";
  const Result<void> written = write_csv(path, trial);
  ASSERT_FALSE(written.ok());
  EXPECT_NE(written.error().message.find("cannot open"), std::string::npos)
      << written.error().message;
  EXPECT_FALSE(std::filesystem::exists(path));
}

// ---------------------------------------------------------------------------------------------

// CSV has no frame count, so a cut at a line end reads as fewer rows; anything else must be
// an error or a consistent trial (never a crash).
TEST(CsvReaderErrors, TruncationsAndMutationsNeverCrash) {
  const std::string full = testing::file_text(bundled("mogapfill_gait-raw.csv"));
  std::mt19937_64 rng(31);
  for (int round = 0; round < 200; ++round) {
    const std::size_t cut = rng() % full.size();
    Result<Trial> trial = parse_csv(std::string_view(full).substr(0, cut), "c.csv");
    if (trial.ok()) {
      testing::expect_consistent(trial.value());
      EXPECT_LE(trial->frame_count(), 142);
    }
  }
  const char replacements[] = {',', '\n', '\r', ' ', '0', '.', '-', 'e', 'N', '"', '\0', '_'};
  for (int round = 0; round < 300; ++round) {
    std::string text = full;
    for (int i = 0; i < 1 + static_cast<int>(rng() % 5); ++i) {
      text[rng() % text.size()] = replacements[rng() % sizeof replacements];
    }
    Result<Trial> trial = parse_csv(text, "c.csv");
    if (trial.ok()) {
      testing::expect_consistent(trial.value());
    } else {
      EXPECT_EQ(trial.error().message.rfind("c.csv: ", 0), 0U);
    }
  }
  for (int round = 0; round < 50; ++round) {
    std::string garbage(1 + rng() % 3000, ' ');
    for (char& c : garbage) c = static_cast<char>(rng());
    Result<Trial> trial = parse_csv(garbage, "g.csv");
    if (trial.ok()) {
      testing::expect_consistent(trial.value());
    }
  }
}

// 60 000 frames × 50 markers with 5 decimals.
TEST(CsvPerformance, ReadsALargeTrialQuickly) {
  const std::ptrdiff_t frames = kSanitized ? 6000 : 60000;
  Trial trial;
  trial.rate_hz = 100.0;
  for (int m = 0; m < 50; ++m) trial.labels.push_back(std::string("M").append(std::to_string(m)));
  trial.positions.resize(frames, 150);
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> coordinate(-2000.0, 2000.0);
  for (std::ptrdiff_t i = 0; i < trial.positions.size(); ++i) {
    trial.positions.data()[i] = std::round(coordinate(rng) * 1e5) / 1e5;
  }
  Result<std::string> text = encode_csv(trial, "big.csv");
  ASSERT_TRUE(text.ok());
  // CPU time, not wall time: the machine running the tests is shared.
  const std::clock_t cpu_start = std::clock();
  const auto start = std::chrono::steady_clock::now();
  Result<Trial> back = parse_csv(text.value(), "big.csv");
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double cpu_seconds = static_cast<double>(std::clock() - cpu_start) / CLOCKS_PER_SEC;
  ASSERT_TRUE(back.ok());
  EXPECT_TRUE(matrices_match(back->positions, trial.positions, 0.0));
  EXPECT_EQ(back->rate_hz, 100.0);
  std::printf("[ perf     ] CSV %td x 50 (%.1f MB) parsed in %.3f s CPU (%.3f s wall)\n", frames,
              static_cast<double>(text->size()) / 1e6, cpu_seconds, seconds);
  if (!kSanitized) {
    EXPECT_LT(cpu_seconds, 2.0);
  }
}

}  // namespace
}  // namespace markerfill::formats
