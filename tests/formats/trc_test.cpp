#include "markerfill/formats/trc.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <random>
#include <string>

#include "test_support.hpp"

namespace markerfill::formats {
namespace {

using testing::bundled;
using testing::matrices_match;

#if defined(__SANITIZE_ADDRESS__)
constexpr bool kSanitized = true;
#else
constexpr bool kSanitized = false;
#endif

Result<Trial> parse(const std::string& text, const ReadOptions& options = {}) {
  return parse_trc(text, "t.trc", options);
}

// A small well-formed TRC; `rows` are appended after the header.
std::string small_trc(const std::string& rows, int frames, const std::string& units = "mm") {
  return "PathFileType\t4\t(X/Y/Z)\tsmall.trc\n"
         "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\t"
         "OrigNumFrames\n"
         "100\t100\t" +
         std::to_string(frames) + "\t2\t" + units + "\t100\t1\t" + std::to_string(frames) +
         "\n"
         "Frame#\tTime\tA\t\t\tB\t\t\n"
         "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n"
         "\n" +
         rows;
}

// The Time column and the header's origin values come back as the file had them: a trial cut
// from a longer capture (frames 57.., time from 0.56 s, camera at 200 Hz) keeps them.
TEST(TrcWriter, KeepsTheTimeColumnAndTheOrigin) {
  const std::string text =
      "PathFileType\t4\t(X/Y/Z)\tcut.trc\n"
      "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\t"
      "OrigNumFrames\n"
      "100\t200\t3\t1\tm\t200\t113\t5000\n"
      "Frame#\tTime\tA\t\t\n"
      "\t\tX1\tY1\tZ1\n"
      "\n"
      "57\t0.56\t0.1\t0.2\t0.3\n"
      "58\t0.57\t0.1\t0.2\t0.3\n"
      "59\t\t0.1\t0.2\t0.3\n";
  const Result<Trial> trial = parse(text);
  ASSERT_TRUE(trial.ok()) << trial.error().message;
  ASSERT_EQ(trial->time_s.size(), 3U);
  EXPECT_EQ(trial->time_s[0], 0.56);
  EXPECT_TRUE(std::isnan(trial->time_s[2]));
  EXPECT_EQ(trial->trc_origin.orig_data_start_frame, 113);
  const Result<std::string> out = encode_trc(*trial, "cut.trc");
  ASSERT_TRUE(out.ok());
  EXPECT_NE(out->find("100\t200\t3\t1\tm\t200\t113\t5000\n"), std::string::npos) << *out;
  EXPECT_NE(out->find("\n57\t0.56\t0.1\t0.2\t0.3\n58\t0.57\t"), std::string::npos) << *out;
  EXPECT_NE(out->find("\n59\t\t0.1\t"), std::string::npos) << *out;
  // A trial from elsewhere: time from the rate, origin from the trial itself.
  Trial fresh = *trial;
  fresh.time_s.clear();
  fresh.trc_origin = {};
  const Result<std::string> plain = encode_trc(fresh, "cut.trc");
  ASSERT_TRUE(plain.ok());
  EXPECT_NE(plain->find("100\t100\t3\t1\tm\t100\t57\t3\n"), std::string::npos) << *plain;
  EXPECT_NE(plain->find("\n57\t0\t0.1\t"), std::string::npos) << *plain;
}

// Golden values: header and labels from the MANIFEST; spot coordinates copied from the text of
// btk_sprint-motion.trc (lines 7, 400 and 794, which hold frames 1, 394 and 788).
TEST(TrcReader, ReadsTheBundledSprintFile) {
  Result<Trial> read = read_trc(bundled("btk_sprint-motion.trc"));
  ASSERT_TRUE(read.ok()) << read.error().message;
  const Trial& trial = read.value();
  testing::expect_consistent(trial);
  EXPECT_EQ(trial.frame_count(), 788);
  EXPECT_EQ(trial.marker_count(), 59);
  EXPECT_EQ(trial.rate_hz, 250.0);
  EXPECT_EQ(trial.units, "mm");
  EXPECT_EQ(trial.first_frame, 1);
  EXPECT_EQ(missing_sample_count(trial), 0);
  EXPECT_EQ(trial.labels.front(), "C7");
  EXPECT_EQ(trial.labels[29], "R.EIAS");
  EXPECT_EQ(trial.labels[30], "LEIAS");
  EXPECT_EQ(trial.labels.back(), "StartArr");
  EXPECT_EQ(trial.positions(0, 0), 161.60107);
  EXPECT_EQ(trial.positions(0, 1), 69.74284);
  EXPECT_EQ(trial.positions(0, 2), 728.04388);
  EXPECT_EQ(trial.positions(393, 87), -224.92676);
  EXPECT_EQ(trial.positions(393, 88), -16.15901);
  EXPECT_EQ(trial.positions(393, 89), 725.80219);
  EXPECT_EQ(trial.positions(787, 174), -1120.33521);
  EXPECT_EQ(trial.positions(787, 175), 77.53883);
  EXPECT_EQ(trial.positions(787, 176), 56.20566);
  EXPECT_EQ(trial.source_format,
            "TRC (CameraRate 250, OrigDataRate 250, OrigDataStartFrame 1, OrigNumFrames 788)");
  EXPECT_EQ(trial.residuals.size(), 0);
  EXPECT_TRUE(trial.states.empty());
}

// Header line 3 with double tabs and padded numbers, as in OpenSim's Rajagopal walk trial.
TEST(TrcReader, ToleratesPaddedDoubleTabHeaders) {
  const std::string text =
      "PathFileType  4\t(X/Y/Z) C:\\some\\path\\\n"
      "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\t"
      "OrigNumFrames\n"
      "  100.0\t\t  100.0\t\t      2\t\t      1\t\t mm\t  100.0\t      1\t      2\n"
      "Frame#\tTime\tR.Shoulder\t\t\n"
      "\t\tX1\tY1\tZ1\n"
      "\n"
      "1\t0.00000\t-652.630\t1529.542\t-94.520\n"
      "2\t0.01000\t-652.640\t1529.552\t-94.530\n";
  Result<Trial> trial = parse(text);
  ASSERT_TRUE(trial.ok()) << trial.error().message;
  EXPECT_EQ(trial->rate_hz, 100.0);
  EXPECT_EQ(trial->frame_count(), 2);
  EXPECT_EQ(trial->labels, std::vector<std::string>{"R.Shoulder"});
  EXPECT_EQ(trial->units, "mm");
  EXPECT_EQ(trial->positions(1, 2), -94.53);
}

TEST(TrcReader, EmptyNanAndZeroSamplesAreMissing) {
  const std::string rows =
      "1\t0\t1\t2\t3\t\t\t\n"              // B empty
      "2\t0.01\tnan\tNaN\tNAN\t4\t5\t6\n"  // A nan in any case
      "3\t0.02\t0\t0\t0\t0\t5\t0\n"        // A exactly 0,0,0; B has one zero only
      "4\t0.03\t1\t-nan\t3\t7\t8\t9\n";    // a single NaN coordinate loses the sample
  Result<Trial> trial = parse(small_trc(rows, 4));
  ASSERT_TRUE(trial.ok()) << trial.error().message;
  const engine::FrameMatrix& p = trial->positions;
  EXPECT_TRUE(engine::marker_observed(p, 0, 0));
  EXPECT_FALSE(engine::marker_observed(p, 0, 1));
  EXPECT_FALSE(engine::marker_observed(p, 1, 0));
  EXPECT_TRUE(engine::marker_observed(p, 1, 1));
  EXPECT_FALSE(engine::marker_observed(p, 2, 0));
  EXPECT_TRUE(engine::marker_observed(p, 2, 1));
  EXPECT_EQ(p(2, 4), 5.0);
  EXPECT_FALSE(engine::marker_observed(p, 3, 0));
  EXPECT_TRUE(std::isnan(p(3, 0)) && std::isnan(p(3, 2)));
  EXPECT_EQ(missing_sample_count(trial.value()), 4);
}

TEST(TrcReader, AcceptsCrlfTrailingTabsAndFrameNumbersFromTheFile) {
  const std::string text =
      small_trc("23\t0.23\t1\t2\t3\t4\t5\t6\t\r\n24\t0.24\t1\t2\t3\t4\t5\t6\t\t\r\n", 2);
  Result<Trial> trial = parse(text);
  ASSERT_TRUE(trial.ok()) << trial.error().message;
  EXPECT_EQ(trial->first_frame, 23);
  EXPECT_EQ(trial->positions(1, 5), 6.0);
}

TEST(TrcReader, UnitsAndRateFallbacksOnlyWhenUnstated) {
  ReadOptions options;
  options.fallback_units = "cm";
  options.fallback_rate_hz = 30.0;
  Result<Trial> stated = parse(small_trc("1\t0\t1\t2\t3\t4\t5\t6\n", 1, "m"), options);
  ASSERT_TRUE(stated.ok());
  EXPECT_EQ(stated->units, "m");
  EXPECT_EQ(stated->rate_hz, 100.0);
  const std::string no_rate =
      "PathFileType\t4\t(X/Y/Z)\tx.trc\nNumFrames\tNumMarkers\n1\t1\nFrame#\tTime\tA\n"
      "\t\tX1\tY1\tZ1\n1\t0\t1\t2\t3\n";
  Result<Trial> silent = parse(no_rate, options);
  ASSERT_TRUE(silent.ok()) << silent.error().message;
  EXPECT_EQ(silent->units, "cm");
  EXPECT_EQ(silent->rate_hz, 30.0);
}

void expect_error(const std::string& text, const std::string& fragment) {
  Result<Trial> trial = parse(text);
  ASSERT_FALSE(trial.ok()) << "expected an error containing '" << fragment << "'";
  const std::string& message = trial.error().message;
  EXPECT_EQ(message.rfind("t.trc: ", 0), 0U) << message;
  EXPECT_NE(message.find(fragment), std::string::npos) << message;
  EXPECT_EQ(message.find('\n'), std::string::npos);
}

TEST(TrcReaderErrors, NameTheProblem) {
  expect_error("", "empty file");
  expect_error("hello\nworld\n", "truncated header");
  expect_error("a\nb\nc\nd\ne\n", "not a TRC file");
  expect_error(small_trc("1\t0\t1\t2\t3\t4\t5\n", 1), "line 7: expected 8 fields");
  expect_error(small_trc("1\t0\t1\t2\t3\t4\t5\t6\t7\n", 1), "expected 8 fields");
  expect_error(small_trc("1\t0\t1\t2\t3\t4\t5\tx6\n", 1), "line 7: field 8 is not a number: 'x6'");
  expect_error(small_trc("one\t0\t1\t2\t3\t4\t5\t6\n", 1), "frame number is not an integer");
  expect_error(small_trc("1\tt\t1\t2\t3\t4\t5\t6\n", 1), "time is not a number");
  expect_error(small_trc("1\t0\t1\t2\t3\t4\t5\t6\n", 2), "NumFrames is 2 but the file has 1");
  expect_error(small_trc("1\t0\t1\t2\t3\t4\t5\t6\n2\t0\t1\t2\t3\t4\t5\t6\n", 1),
               "NumFrames is 1 but the file has 2");
  std::string wrong_markers = small_trc("", 0);
  wrong_markers.replace(wrong_markers.find("\t2\tmm"), 5, "\t3\tmm");
  expect_error(wrong_markers, "found 2 marker labels but NumMarkers is 3");
  std::string bad_count = small_trc("", 0);
  bad_count.replace(bad_count.find("100\t100\t0"), 9, "100\t100\tx");
  expect_error(bad_count, "NumFrames is not a frame count");
  std::string short_values = small_trc("", 0);
  short_values.replace(short_values.find("\tmm\t"), 4, "\t\t");
  expect_error(short_values, "line 2 names 8 fields but line 3 has 7 values");
}

// ---------------------------------------------------------------------------------------------

TEST(TrcWriter, WritesTheStandardHeader) {
  Trial trial;
  trial.labels = {"LASI", "RASI"};
  trial.units = "mm";
  trial.rate_hz = 50.0;
  trial.first_frame = 10;
  trial.positions.resize(2, 6);
  trial.positions << 1.5, 2, 3, 4, 5, 6, std::nan(""), 8, 9, 10.25, 11, 12;
  Result<std::string> text = encode_trc(trial, "walk.trc");
  ASSERT_TRUE(text.ok()) << text.error().message;
  EXPECT_EQ(text.value(),
            "PathFileType\t4\t(X/Y/Z)\twalk.trc\n"
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\t"
            "OrigNumFrames\n"
            "50\t50\t2\t2\tmm\t50\t10\t2\n"
            "Frame#\tTime\tLASI\t\t\tRASI\t\t\n"
            "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n"
            "\n"
            "10\t0\t1.5\t2\t3\t4\t5\t6\n"
            "11\t0.02\t\t\t\t10.25\t11\t12\n");
}

TEST(TrcWriter, RoundTripsRandomTrialsExactly) {
  const std::ptrdiff_t sizes[][2] = {{1, 1}, {1, 9}, {17, 1}, {60, 6}, {0, 3}};
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    for (const auto& size : sizes) {
      std::mt19937_64 rng(seed * 104729 + static_cast<std::uint64_t>(size[0] * 13 + size[1]));
      testing::RandomTrialSpec spec;
      spec.frames = size[0];
      spec.markers = size[1];
      spec.gap_probability = 0.25;
      const Trial trial = testing::random_trial(rng, spec);
      Result<std::string> text = encode_trc(trial, "r.trc");
      ASSERT_TRUE(text.ok()) << text.error().message;
      Result<Trial> back = parse_trc(text.value(), "r.trc");
      ASSERT_TRUE(back.ok()) << back.error().message;
      EXPECT_TRUE(matrices_match(back->positions, trial.positions, 0.0));
      EXPECT_EQ(back->labels, trial.labels);
      EXPECT_EQ(back->units, trial.units);
      EXPECT_EQ(back->rate_hz, trial.rate_hz);
      if (trial.frame_count() > 0) {
        EXPECT_EQ(back->first_frame, trial.first_frame);
      }
    }
  }
}

TEST(TrcWriter, RereadsTheBundledFileUnchanged) {
  Result<Trial> original = read_trc(bundled("btk_sprint-motion.trc"));
  ASSERT_TRUE(original.ok());
  testing::TempDir dir;
  const std::filesystem::path path = dir.path() / "copy.trc";
  ASSERT_TRUE(write_trc(path, original.value()).ok());
  Result<Trial> back = read_trc(path);
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_TRUE(matrices_match(back->positions, original->positions, 0.0));
  EXPECT_EQ(back->labels, original->labels);
  EXPECT_EQ(back->rate_hz, 250.0);
}

TEST(TrcWriterErrors, RefusesWhatTrcCannotHold) {
  Trial trial;
  trial.labels = {"A"};
  trial.positions = engine::FrameMatrix::Constant(1, 3, 1.0);
  Result<std::string> no_units = encode_trc(trial, "x.trc");
  ASSERT_FALSE(no_units.ok());
  EXPECT_NE(no_units.error().message.find("no length unit"), std::string::npos);
  trial.units = "mm";
  trial.labels = {"has\ttab"};
  EXPECT_FALSE(encode_trc(trial, "x.trc").ok());
  trial.labels = {""};
  EXPECT_FALSE(encode_trc(trial, "x.trc").ok());
  trial.labels = {"A", "B"};
  EXPECT_FALSE(encode_trc(trial, "x.trc").ok());
  const Result<void> written = write_trc("/nonexistent_dir_for_markerfill/x.trc", Trial{});
  ASSERT_FALSE(written.ok());
  EXPECT_EQ(written.error().message.rfind("/nonexistent_dir_for_markerfill/x.trc: ", 0), 0U)
      << written.error().message;
}

// ---------------------------------------------------------------------------------------------

// A cut file is an error, or the same trial except (possibly) the last sample of the last row
// (digits cut off the final number cannot be detected in a text format).
TEST(TrcReaderErrors, TruncationAtManyCutPoints) {
  const std::string full = testing::file_text(bundled("btk_sprint-motion.trc"));
  Result<Trial> reference = parse_trc(full, "s.trc");
  ASSERT_TRUE(reference.ok());
  std::mt19937_64 rng(5);
  std::vector<std::size_t> cuts;
  for (std::size_t cut = 0; cut < 4000; cut += 23) cuts.push_back(cut);
  for (int i = 0; i < 150; ++i) cuts.push_back(rng() % full.size());
  for (std::size_t back = 1; back < 40; ++back) cuts.push_back(full.size() - back);
  for (std::size_t cut : cuts) {
    Result<Trial> trial = parse_trc(std::string_view(full).substr(0, cut), "s.trc");
    if (!trial.ok()) {
      continue;
    }
    ASSERT_EQ(trial->frame_count(), reference->frame_count()) << "cut at " << cut;
    engine::FrameMatrix expected = reference->positions;
    engine::FrameMatrix got = trial->positions;
    for (std::ptrdiff_t c = got.cols() - 3; c < got.cols(); ++c) {
      got(got.rows() - 1, c) = expected(got.rows() - 1, c);
    }
    EXPECT_TRUE(matrices_match(got, expected, 0.0)) << "cut at " << cut;
  }
}

TEST(TrcReaderErrors, RandomMutationsNeverCrash) {
  const std::string full = testing::file_text(bundled("btk_sprint-motion.trc")).substr(0, 60000);
  std::mt19937_64 rng(77);
  const char replacements[] = {'\t', '\n', '\r', ' ', '0', '9', '.', '-', 'e', 'n', '\0', ','};
  for (int round = 0; round < 300; ++round) {
    std::string text = full;
    const int edits = 1 + static_cast<int>(rng() % 6);
    for (int i = 0; i < edits; ++i) {
      const std::size_t at = (rng() % 3 == 0) ? rng() % text.size() : rng() % 2000;
      text[at] = replacements[rng() % sizeof replacements];
    }
    Result<Trial> trial = parse_trc(text, "m.trc");
    if (trial.ok()) {
      testing::expect_consistent(trial.value());
    } else {
      EXPECT_EQ(trial.error().message.rfind("m.trc: ", 0), 0U);
    }
  }
  std::string garbage(5000, ' ');
  for (char& c : garbage) c = static_cast<char>(rng());
  EXPECT_FALSE(parse_trc(garbage, "g.trc").ok());
}

// 60 000 frames × 50 markers with 5 decimals, as motion-capture exporters write them.
TEST(TrcPerformance, ReadsALargeTrialQuickly) {
  const std::ptrdiff_t frames = kSanitized ? 6000 : 60000;
  Trial trial;
  trial.units = "mm";
  trial.rate_hz = 100.0;
  for (int m = 0; m < 50; ++m) trial.labels.push_back(std::string("M").append(std::to_string(m)));
  trial.positions.resize(frames, 150);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> coordinate(-2000.0, 2000.0);
  for (std::ptrdiff_t i = 0; i < trial.positions.size(); ++i) {
    trial.positions.data()[i] = std::round(coordinate(rng) * 1e5) / 1e5;
  }
  Result<std::string> text = encode_trc(trial, "big.trc");
  ASSERT_TRUE(text.ok());
  // CPU time, not wall time: the machine running the tests is shared.
  const std::clock_t cpu_start = std::clock();
  const auto start = std::chrono::steady_clock::now();
  Result<Trial> back = parse_trc(text.value(), "big.trc");
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double cpu_seconds = static_cast<double>(std::clock() - cpu_start) / CLOCKS_PER_SEC;
  ASSERT_TRUE(back.ok());
  EXPECT_TRUE(matrices_match(back->positions, trial.positions, 0.0));
  std::printf("[ perf     ] TRC %td x 50 (%.1f MB) parsed in %.3f s CPU (%.3f s wall)\n", frames,
              static_cast<double>(text->size()) / 1e6, cpu_seconds, seconds);
  if (!kSanitized) {
    EXPECT_LT(cpu_seconds, 2.0);
  }
}

}  // namespace
}  // namespace markerfill::formats
