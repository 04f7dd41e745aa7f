#include "markerfill/app/evaluation.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include "markerfill/app/trial_units.hpp"
#include "markerfill/formats/trial_io.hpp"

namespace markerfill::app {
namespace {

const std::filesystem::path data_dir = MARKERFILL_TEST_DATA_DIR;
const std::filesystem::path tennis = data_dir / "ktk_derrick_tennis-serve.c3d";

EvaluationTrial load(const std::filesystem::path& path) {
  formats::Result<formats::Trial> read = formats::read_trial(path);
  EXPECT_TRUE(read.ok()) << (read.ok() ? "" : read.error().message);
  if (!read) return {};
  const formats::Result<UnitScale> scale = unit_scale(*read, path.string());
  EXPECT_TRUE(scale.ok());
  return EvaluationTrial{path.filename().string(), read->positions * scale->mm_per_unit,
                         read->rate_hz};
}

EvaluationConfig config_for(const std::string& gaps, const std::string& markers,
                            const std::string& methods, long repeats, std::uint64_t seed) {
  EvaluationConfig config;
  EXPECT_TRUE(parse_gap_lengths(gaps, config.gaps));
  EXPECT_TRUE(parse_marker_specs(markers, config.markers));
  EXPECT_TRUE(parse_method_list(methods, config.methods));
  config.repeats = repeats;
  config.seed = seed;
  return config;
}

const ErrorSummary& result_of(const EvaluationReport& report, const std::string& gap,
                              const std::string& markers, const std::string& method) {
  const auto m = static_cast<std::size_t>(
      std::find(report.methods.begin(), report.methods.end(), method) - report.methods.begin());
  for (const ConditionResult& c : report.conditions) {
    if (c.gap_label == gap && c.markers_label == markers) return c.methods.at(m);
  }
  ADD_FAILURE() << "no condition " << gap << " / " << markers;
  static const ErrorSummary none;
  return none;
}

TEST(EvaluateParsers, GapLengths) {
  std::vector<GapLengthSpec> gaps;
  ASSERT_TRUE(parse_gap_lengths("12, 60,0.5s,2S", gaps));
  ASSERT_EQ(gaps.size(), 4U);
  EXPECT_EQ(gaps[0].frames(50.0), 12);
  EXPECT_EQ(gaps[1].frames(200.0), 60);
  EXPECT_EQ(gaps[2].label, "0.5s");
  EXPECT_EQ(gaps[2].frames(50.0), 25);
  EXPECT_EQ(gaps[2].frames(120.0), 60);
  EXPECT_EQ(gaps[2].frames(0.0), 60);  // unknown rate: 120 Hz
  EXPECT_EQ(gaps[3].frames(100.0), 200);
  for (const char* bad : {"", "abc", "0", "-5", "1.5", "s", "10,,20", "0s"}) {
    EXPECT_FALSE(parse_gap_lengths(bad, gaps)) << bad;
  }
}

TEST(EvaluateParsers, MarkersAndMethods) {
  std::vector<MarkerSpec> markers;
  ASSERT_TRUE(parse_marker_specs("1,3,all,blackout", markers));
  ASSERT_EQ(markers.size(), 4U);
  EXPECT_EQ(markers[1].count, 3);
  EXPECT_EQ(markers[2].count, 0);
  EXPECT_EQ(markers[3].label, "all");
  for (const char* bad : {"0", "x", "2.5", "-1"}) EXPECT_FALSE(parse_marker_specs(bad, markers));

  std::vector<std::string> methods;
  ASSERT_TRUE(parse_method_list("all", methods));
  EXPECT_EQ(methods, evaluation_method_names());
  ASSERT_TRUE(parse_method_list("ours,linear,ours", methods));
  EXPECT_EQ(methods, (std::vector<std::string>{"ours", "linear"}));
  EXPECT_FALSE(parse_method_list("ours,bogus", methods));
  for (const std::string& name : evaluation_method_names()) {
    EXPECT_TRUE(make_evaluation_method(name).has_value()) << name;
  }
  EXPECT_EQ(streaming_lag_s("stream-0.25"), 0.25);
  EXPECT_FALSE(streaming_lag_s("ours"));
}

TEST(Evaluate, SameSeedSameJsonAndSeedMatters) {
  const std::vector<EvaluationTrial> trials = {load(tennis)};
  const EvaluationConfig config = config_for("25,0.5s", "1,all", "linear,spline,ours", 2, 7);
  const std::string a = json_report(run_evaluation(trials, config), false);
  const std::string b = json_report(run_evaluation(trials, config), false);
  EXPECT_EQ(a, b);
  EvaluationConfig other = config;
  other.seed = 8;
  EXPECT_NE(a, json_report(run_evaluation(trials, other), false));
}

TEST(Evaluate, HiddenSampleCountsMatchTheConditions) {
  const EvaluationTrial trial = load(tennis);
  const EvaluationConfig config = config_for("10,40", "1,3", "linear,cv-kalman", 5, 3);
  const EvaluationReport report = run_evaluation({trial}, config);
  ASSERT_EQ(report.conditions.size(), 4U);
  for (const ConditionResult& c : report.conditions) {
    EXPECT_EQ(c.gaps, 5) << c.gap_label << "/" << c.markers_label;
    const Eigen::Index length = c.gap_label == "10" ? 10 : 40;
    const Eigen::Index k = c.markers_label == "1" ? 1 : 3;
    EXPECT_DOUBLE_EQ(c.mean_gap_frames, static_cast<double>(length));
    EXPECT_DOUBLE_EQ(c.mean_gap_s, static_cast<double>(length) / trial.rate_hz);
    for (const ErrorSummary& s : c.methods) {
      EXPECT_EQ(s.samples + s.unfilled, 5 * length * k);
      EXPECT_EQ(s.unfilled, 0);
    }
    EXPECT_LT(c.methods[0].coverage_1sd, 0.0);  // linear: no sd
    EXPECT_GE(c.methods[1].coverage_1sd, 0.0);  // cv-kalman reports one
    EXPECT_EQ(c.methods[1].sd_samples, 5 * length * k);
  }
  ASSERT_EQ(report.trials.size(), 1U);
  EXPECT_GE(report.trials[0].punched_trials, 5);
  EXPECT_EQ(report.timing[0].fills, report.trials[0].punched_trials);
}

// The per-gap rows are the per-trial figures taken apart: one row per simulated gap, and each
// method's filled-sample-weighted mean over a trial's rows of a condition is its mean there.
TEST(Evaluate, PerGapRowsAddUpToThePerTrialMeans) {
  const EvaluationTrial trial = load(tennis);
  const EvaluationConfig config = config_for("10,40", "1,3", "linear,spline,cv-kalman", 4, 9);
  const EvaluationReport report = run_evaluation({trial}, config);
  std::int64_t gaps = 0;
  for (const ConditionResult& c : report.conditions) gaps += c.gaps;
  ASSERT_EQ(static_cast<std::int64_t>(report.per_gap.size()), gaps);
  ASSERT_FALSE(report.per_trial.empty());
  for (const TrialConditionResult& row : report.per_trial) {
    for (std::size_t m = 0; m < report.methods.size(); ++m) {
      double sum = 0.0;
      std::int64_t filled = 0;
      for (const GapResult& g : report.per_gap) {
        if (g.gap_label != row.gap_label || g.markers_label != row.markers_label) continue;
        EXPECT_EQ(g.markers.size(), row.markers_label == "1" ? 1U : 3U);
        EXPECT_EQ(g.length_frames, row.gap_label == "10" ? 10 : 40);
        if (g.filled_samples[m] == 0) continue;
        sum += g.mean_mm[m] * static_cast<double>(g.filled_samples[m]);
        filled += g.filled_samples[m];
      }
      EXPECT_EQ(filled, row.methods[m].samples) << row.gap_label << " " << report.methods[m];
      EXPECT_NEAR(sum / static_cast<double>(filled), row.methods[m].mean_mm,
                  1e-9 * row.methods[m].mean_mm)
          << row.gap_label << "/" << row.markers_label << " " << report.methods[m];
    }
  }
  const std::string csv = gaps_csv_report(report);
  EXPECT_EQ(static_cast<std::size_t>(std::count(csv.begin(), csv.end(), '\n')),
            report.per_gap.size() + 1);
  EXPECT_EQ(csv.rfind("file,gap,markers,repeat,start_frame,length_frames,hidden_markers,"
                      "linear_mean_mm,spline_mean_mm,cv-kalman_mean_mm,",
                      0),
            0U);
}

TEST(Evaluate, OneGapPerTrialFillsOncePerGap) {
  const EvaluationConfig packed = config_for("10,20", "1", "linear", 3, 5);
  EvaluationConfig single = packed;
  single.gaps_per_trial = 1;
  const EvaluationTrial trial = load(tennis);
  const EvaluationReport a = run_evaluation({trial}, packed);
  const EvaluationReport b = run_evaluation({trial}, single);
  EXPECT_EQ(b.trials[0].punched_trials, 6);
  EXPECT_LT(a.trials[0].punched_trials, b.trials[0].punched_trials);  // 1092 frames hold both
}

// Issue acceptance test: on a real complete recording with 1 s gaps, the subspace Kalman
// smoother beats linear interpolation.
TEST(Evaluate, OursBeatsLinearOnOneSecondGaps) {
  const std::vector<EvaluationTrial> trials = {load(tennis)};
  const EvaluationConfig config = config_for("1s", "1,3", "linear,ours", 6, 2016);
  const EvaluationReport report = run_evaluation(trials, config);
  for (const char* markers : {"1", "3"}) {
    const ErrorSummary& linear = result_of(report, "1s", markers, "linear");
    const ErrorSummary& ours = result_of(report, "1s", markers, "ours");
    ASSERT_GT(linear.samples, 0);
    EXPECT_EQ(ours.samples, linear.samples);
    EXPECT_LT(ours.mean_mm, linear.mean_mm) << markers << " marker(s)";
  }
}

TEST(Evaluate, StreamingIsScoredAfterWarmupOnTheSameSamples) {
  const EvaluationConfig config = config_for("0.5s", "2", "linear,stream-0.25", 2, 9);
  const EvaluationReport report = run_evaluation({load(tennis)}, config);
  const ErrorSummary& linear = result_of(report, "0.5s", "2", "linear");
  const ErrorSummary& stream = result_of(report, "0.5s", "2", "stream-0.25");
  EXPECT_EQ(linear.samples, 2 * 25 * 2);
  EXPECT_EQ(stream.samples + stream.unfilled, linear.samples);
  EXPECT_EQ(stream.unfilled, 0);  // gaps start after the 2 s warm-up
  EXPECT_GE(stream.coverage_2sd, 0.0);
}

TEST(Evaluate, SkipsWhatCannotBeSimulated) {
  EvaluationTrial tiny;
  tiny.name = "tiny";
  tiny.rate_hz = 100.0;
  tiny.frames_mm = engine::FrameMatrix::Constant(20, 6, 1.0);
  const EvaluationConfig config = config_for("5,30", "1,3", "linear", 2, 1);
  const EvaluationReport report = run_evaluation({tiny}, config);
  for (const ConditionResult& c : report.conditions) {
    if (c.gap_label == "5" && c.markers_label == "1") {
      EXPECT_EQ(c.gaps, 2);
    } else {
      EXPECT_EQ(c.gaps, 0) << c.gap_label << "/" << c.markers_label;
    }
  }
  EXPECT_EQ(report.notes.size(), 3U);  // 5/3, 30/1, 30/3
  const std::string md = markdown_report(report, true);
  EXPECT_NE(md.find("skipped"), std::string::npos);
}

// Accuracy and calibration of the default offline fill (fused) on the bundled real trials,
// pooled over them: no worse than the published method at 1 s, than the spline at 0.1 s, and
// the reported sd covers the hidden coordinates near the Gaussian 68 % / 95 %. Margins leave
// room for the few simulated gaps (measured values in docs/accuracy-fusion.md).
TEST(Evaluate, FusedIsAccurateAndCalibratedOnBundledTrials) {
  const std::vector<EvaluationTrial> trials = {load(tennis),
                                               load(data_dir / "btk_optitrack_mocap36.c3d"),
                                               load(data_dir / "btk_sprint-motion.trc")};
  const EvaluationConfig config = config_for("0.1s,1s", "1", "spline,published,fused,ours", 2, 1);
  const EvaluationReport report = run_evaluation(trials, config);
  const ErrorSummary& spline_short = result_of(report, "0.1s", "1", "spline");
  const ErrorSummary& fused_short = result_of(report, "0.1s", "1", "fused");
  const ErrorSummary& published = result_of(report, "1s", "1", "published");
  const ErrorSummary& fused = result_of(report, "1s", "1", "fused");
  const ErrorSummary& ours = result_of(report, "1s", "1", "ours");
  std::printf(
      "0.1 s: spline %.2f fused %.2f mm (%.0f / %.0f %%); 1 s: published %.2f fused %.2f mm "
      "(%.0f / %.0f %%)\n",
      spline_short.mean_mm, fused_short.mean_mm, 100 * fused_short.coverage_1sd,
      100 * fused_short.coverage_2sd, published.mean_mm, fused.mean_mm, 100 * fused.coverage_1sd,
      100 * fused.coverage_2sd);
  ASSERT_GT(fused.samples, 0);
  EXPECT_EQ(ours.mean_mm, fused.mean_mm);  // `ours` is the default fill
  EXPECT_LE(fused_short.mean_mm, 1.15 * spline_short.mean_mm);
  EXPECT_LE(fused.mean_mm, 1.1 * published.mean_mm);
  for (const ErrorSummary* s : {&fused_short, &fused}) {
    EXPECT_GT(s->coverage_1sd, 0.55);
    EXPECT_LT(s->coverage_1sd, 0.90);
    EXPECT_GT(s->coverage_2sd, 0.75);
  }
}

// Long gaps (0.5 / 1 / 2 s) pooled over the bundled real trials, sample-weighted as the
// evaluate report: the default fill (with the nearest-pose predictor) is well below the
// published method and the smoother alone, and its 2σ coverage stays near 95 %
// (docs/accuracy-fusion.md has the measured figures on the shared trials).
TEST(Evaluate, FusedBeatsThePublishedMethodOnLongGapsOfBundledTrials) {
  const std::vector<EvaluationTrial> trials = {load(tennis),
                                               load(data_dir / "btk_optitrack_mocap36.c3d"),
                                               load(data_dir / "btk_sprint-motion.trc")};
  const EvaluationConfig config = config_for("0.5s,1s,2s", "1", "published,subspace,ours", 2, 1);
  const EvaluationReport report = run_evaluation(trials, config);
  double samples = 0.0;
  double published = 0.0;
  double subspace = 0.0;
  double ours = 0.0;
  double within_2sd = 0.0;
  for (const std::string gap : {"0.5s", "1s", "2s"}) {
    const ErrorSummary& p = result_of(report, gap, "1", "published");
    const ErrorSummary& s = result_of(report, gap, "1", "subspace");
    const ErrorSummary& o = result_of(report, gap, "1", "ours");
    ASSERT_GT(o.samples, 0) << gap;
    const double n = static_cast<double>(o.samples);
    samples += n;
    published += n * p.mean_mm;
    subspace += n * s.mean_mm;
    ours += n * o.mean_mm;
    within_2sd += n * o.coverage_2sd;
  }
  std::printf(
      "gaps >= 0.5 s pooled: published %.2f subspace %.2f ours %.2f mm, ours 2 sd %.0f %%\n",
      published / samples, subspace / samples, ours / samples, 100 * within_2sd / samples);
  EXPECT_LE(ours, 0.6 * published);
  EXPECT_LE(ours, 0.6 * subspace);
  EXPECT_GE(within_2sd / samples, 0.85);
}

// evaluate --rate: the rate of a file that states none (the CSV has no time column), never
// over one the file states.
TEST(Evaluate, FallbackRateOnlyWhereTheFileHasNone) {
  const Expected<EvaluationInput, Error> csv =
      read_evaluation_trial((data_dir / "mogapfill_gait-raw.csv").string(), "", 60.0);
  ASSERT_TRUE(csv) << csv.error().message;
  EXPECT_EQ(csv->trial.rate_hz, 60.0);
  EXPECT_TRUE(csv->units_assumed);
  const Expected<EvaluationInput, Error> c3d = read_evaluation_trial(tennis.string(), "", 60.0);
  ASSERT_TRUE(c3d);
  EXPECT_EQ(c3d->trial.rate_hz, 50.0);
  EXPECT_FALSE(c3d->units_assumed);
}

}  // namespace
}  // namespace markerfill::app
