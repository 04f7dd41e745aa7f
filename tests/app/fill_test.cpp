#include "markerfill/app/fill.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <new>
#include <thread>

#include "markerfill/app/fill_limits.hpp"
#include "markerfill/app/model_schedule.hpp"
#include "markerfill/app/trial_units.hpp"
#include "markerfill/formats/trial_io.hpp"

namespace markerfill::app {
namespace {

const std::filesystem::path tennis_nan =
    std::filesystem::path(MARKERFILL_TEST_DATA_DIR) / "ktk_derrick_tennis-serve-nan.c3d";

engine::FrameMatrix load_mm(const std::filesystem::path& path, double& rate_hz) {
  formats::Result<formats::Trial> read = formats::read_trial(path);
  EXPECT_TRUE(read.ok());
  if (!read) return {};
  const formats::Result<UnitScale> scale = unit_scale(*read, path.string());
  rate_hz = read->rate_hz;
  return read->positions * scale->mm_per_unit;
}

// --method picks the offline predictor set: subspace is the single-predictor fill, the default
// (fused) names what filled each sample and differs from it only on gap samples.
TEST(Fill, MethodSelectsThePredictors) {
  double rate_hz = 0.0;
  const engine::FrameMatrix frames = load_mm(tennis_nan, rate_hz);
  ASSERT_GT(frames.rows(), 0);
  FillRequest request;
  request.edges = "fill";  // every gap filled, as the engine alone fills them
  Expected<FillPlan, Error> plan = request.validate();
  ASSERT_TRUE(plan);
  engine::FillReport report;
  const engine::FillResult fused = fill_frames(frames, rate_hz, *plan, report).value();
  EXPECT_GT(report.fused_gaps, 0);
  request.method = "subspace";
  plan = request.validate();
  ASSERT_TRUE(plan);
  const engine::FillResult subspace = fill_frames(frames, rate_hz, *plan, report).value();
  EXPECT_EQ(report.fused_gaps, 0);
  const engine::FillResult reference =
      engine::fill_offline(frames, engine::FillOptions::subspace());
  EXPECT_TRUE(((subspace.positions.array() == reference.positions.array()) ||
               (subspace.positions.array().isNaN() && reference.positions.array().isNaN()))
                  .all());

  ASSERT_EQ(fused.predictors.size(), fused.states.size());
  std::int64_t beyond_subspace = 0;  // samples filled by another predictor than the smoother
  for (std::size_t i = 0; i < fused.states.size(); ++i) {
    const bool filled = fused.states[i] == engine::SampleState::filled ||
                        fused.states[i] == engine::SampleState::coasted;
    EXPECT_EQ(filled, fused.predictors[i] != engine::predictor_none) << i;
    beyond_subspace += (fused.predictors[i] & ~engine::predictor_subspace) != 0;
    if (fused.states[i] == engine::SampleState::observed) {
      const Eigen::Index t = static_cast<Eigen::Index>(i) / (frames.cols() / 3);
      const Eigen::Index k = static_cast<Eigen::Index>(i) % (frames.cols() / 3);
      EXPECT_EQ(fused.positions.row(t).segment<3>(3 * k), frames.row(t).segment<3>(3 * k));
    }
  }
  EXPECT_GT(beyond_subspace, 0);
}

// The CLI's (and the Python binding's) thread runner: a std::bad_alloc in one task is
// rethrown on the caller after the other tasks ran to the end (their threads joined).
TEST(Fill, ThreadTaskRunnerJoinsThenRethrowsBadAlloc) {
  std::atomic<int> finished{0};
  const std::vector<std::function<void()>> tasks = {
      [&]() {
        std::this_thread::sleep_for(std::chrono::milliseconds(30));
        ++finished;
      },
      []() { throw std::bad_alloc(); },
      [&]() {
        std::this_thread::sleep_for(std::chrono::milliseconds(30));
        ++finished;
      },
  };
  EXPECT_THROW(thread_task_runner()(tasks), std::bad_alloc);
  EXPECT_EQ(finished.load(), 2);
}

// The size estimate: the D² term of the model fits dominates wide trials, a pairwise fit costs
// more than a complete-frame one, and the cap refuses with one line naming the flag.
TEST(FillLimits, EstimateGrowsWithSizeAndThePairwiseFitCostsMore) {
  const double gib = 1024.0 * 1024.0 * 1024.0;
  // The trial: 3 000 markers x 40 frames (pairwise fit) needs more than 8 GB.
  EXPECT_GT(estimate_fill_bytes(40, 3000, true), 8e9);
  EXPECT_LT(estimate_fill_bytes(40, 3000, false), estimate_fill_bytes(40, 3000, true));
  EXPECT_LT(estimate_fill_bytes(1000, 50), estimate_fill_bytes(2000, 50));
  EXPECT_TRUE(check_fill_size(40, 3000, true, 0.0));  // 0 = no cap
  EXPECT_TRUE(check_fill_size(1000, 50, true, default_fill_max_memory_gib));
  const auto refused = check_fill_size(40, 3000, true, default_fill_max_memory_gib);
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().message.find("--max-memory-gib"), std::string::npos);
  EXPECT_EQ(refused.error().message.find('\n'), std::string::npos);
  EXPECT_GT(estimate_fill_bytes(40, 3000, true) / gib, default_fill_max_memory_gib);
}

// fit_uses_pairwise_moments decides as fit_subspace: complete frames when there are enough
// (over the markers seen often enough), pairwise moments otherwise or with --training all.
TEST(FillLimits, PairwiseFitIsDetectedAsTheEngineChoosesIt) {
  engine::FrameMatrix frames = engine::FrameMatrix::Constant(100, 6, 1.0);
  engine::ModelOptions options;
  EXPECT_FALSE(fit_uses_pairwise_moments(frames, options));
  options.training = engine::TrainingFrames::all_frames;
  EXPECT_TRUE(fit_uses_pairwise_moments(frames, options));
  options = engine::ModelOptions{};
  // Marker 1 missing in 80 of 100 frames: 20 complete frames, fewer than 30.
  frames.block(0, 3, 80, 3).setConstant(std::nan(""));
  EXPECT_TRUE(fit_uses_pairwise_moments(frames, options));
  options.training = engine::TrainingFrames::complete_only;
  EXPECT_FALSE(fit_uses_pairwise_moments(frames, options));
  // A marker never seen does not make every frame incomplete.
  options = engine::ModelOptions{};
  frames.block(0, 3, 100, 3).setConstant(std::nan(""));
  EXPECT_FALSE(fit_uses_pairwise_moments(frames, options));
}

// Every setting is checked in validate(), one line naming the flag; the defaults are valid and
// the method names are the table's.
TEST(FillRequest, ValidateRefusesEachBadSettingWithOneLine) {
  ASSERT_TRUE(FillRequest{}.validate());
  for (const std::string& name : fill_method_names()) {
    FillRequest request;
    request.method = name;
    const Expected<FillPlan, Error> plan = request.validate();
    ASSERT_TRUE(plan) << name;
    EXPECT_EQ(plan->method, *fill_method_from_name(name));
  }
  EXPECT_EQ(fill_method_choices(), "subspace, relational, exemplar or fused");
  struct Case {
    std::function<void(FillRequest&)> set;
    std::string flag;
  };
  const std::vector<Case> cases = {
      {[](FillRequest& r) { r.method = "magic"; }, "--method"},
      {[](FillRequest& r) { r.lag_frames = -1; }, "--lag"},
      {[](FillRequest& r) { r.warmup_frames = 0; }, "--warmup"},
      {[](FillRequest& r) { r.rank = 0; }, "--rank"},
      {[](FillRequest& r) {
         r.rank = 3;
         r.tol = 0.01;
       },
       "--tol excludes --rank"},
      {[](FillRequest& r) { r.sigma_r = 0.0; }, "--sigma-r"},
      {[](FillRequest& r) { r.sigma_r = std::nan(""); }, "--sigma-r"},
      {[](FillRequest& r) { r.training = "some"; }, "--training"},
      {[](FillRequest& r) { r.process_noise = "cov"; }, "--process-noise"},
      {[](FillRequest& r) { r.tol = 1.0; }, "--tol must be in (0, 1)"},
      {[](FillRequest& r) { r.max_memory_gib = -1.0; }, "--max-memory-gib"},
      {[](FillRequest& r) { r.model_schedule = "schedule.json"; }, "--model-schedule needs --lag"},
  };
  for (const Case& c : cases) {
    FillRequest request;
    c.set(request);
    const Expected<FillPlan, Error> plan = request.validate();
    ASSERT_FALSE(plan) << c.flag;
    EXPECT_NE(plan.error().message.find(c.flag), std::string::npos) << plan.error().message;
    EXPECT_EQ(plan.error().message.find('\n'), std::string::npos);
  }
}

// The model schedule is read once, by validate(): a file that is not one is a usage error, a
// good one lands in the plan.
TEST(FillRequest, ValidateReadsTheModelScheduleOnce) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() /
      ("markerfill_schedule_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()));
  std::filesystem::create_directories(dir);
  FillRequest request;
  request.lag_frames = 30;
  request.model_schedule = (dir / "bad.json").string();
  {
    std::ofstream bad(request.model_schedule);
    bad << "{\"schedule\": [{\"version\": 1}]}";
  }
  Expected<FillPlan, Error> plan = request.validate();
  ASSERT_FALSE(plan);
  EXPECT_NE(plan.error().message.find("is not a model schedule"), std::string::npos);
  request.model_schedule = (dir / "good.json").string();
  {
    std::ofstream good(request.model_schedule);
    good << "{\"schedule\": [{\"version\": 1, \"first_frame\": 240, \"snapshot_frame\": "
            "240}, {\"version\": 2, \"first_frame\": 600, \"snapshot_frame\": 590}]}";
  }
  plan = request.validate();
  ASSERT_TRUE(plan) << plan.error().message;
  ASSERT_EQ(plan->schedule.size(), 2u);
  EXPECT_EQ(plan->schedule[1].version, 2u);
  EXPECT_EQ(plan->schedule[1].first_frame, 600);
  EXPECT_EQ(plan->schedule[1].snapshot_frame, 590);
  std::filesystem::remove_all(dir);
}

// fill_positions: the same fill in another unit gives the same result in that unit.
TEST(Fill, PositionsInMetresFillAsInMillimetres) {
  double rate_hz = 0.0;
  const engine::FrameMatrix frames = load_mm(tennis_nan, rate_hz);
  ASSERT_GT(frames.rows(), 0);
  Expected<FillPlan, Error> plan = FillRequest{}.validate();
  ASSERT_TRUE(plan);
  const Expected<ScaledFill, Error> mm = fill_positions(frames, rate_hz, "mm", *plan, "x");
  const engine::FrameMatrix metres = frames / 1000.0;
  const Expected<ScaledFill, Error> m = fill_positions(metres, rate_hz, "m", *plan, "x");
  ASSERT_TRUE(mm && m);
  EXPECT_EQ(mm->result.states, m->result.states);
  const Eigen::ArrayXXd diff = (mm->result.positions / 1000.0 - m->result.positions).array();
  EXPECT_LT(diff.isNaN().select(0.0, diff.abs()).maxCoeff(), 1e-9);
  const Expected<ScaledFill, Error> bad = fill_positions(frames, rate_hz, "furlong", *plan, "x");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("x: unknown length unit 'furlong'"), std::string::npos);
}

// --- the gap policy on real files -------------------------------------------------------------

struct TempDir {
  std::filesystem::path path =
      std::filesystem::temp_directory_path() /
      ("markerfill_app_fill_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()));
  TempDir() { std::filesystem::create_directories(path); }
  ~TempDir() { std::filesystem::remove_all(path); }
};

Expected<FillFileSummary, FillFileError> fill_to(const std::filesystem::path& input,
                                                 const std::filesystem::path& output,
                                                 const FillRequest& fill) {
  FillFileRequest request;
  request.input = input.string();
  request.output = output.string();
  request.fill = fill;
  return fill_file(request, FillFileEvents{});
}

// btk_optitrack_mocap36 ends in frames where no marker is seen: whatever the edge setting,
// none of them is written as a valid C3D point (they were a frozen pose before).
TEST(FillFile, TrailingEmptyFramesOfOptitrackStayMissing) {
  for (const std::filesystem::path& dir : {std::filesystem::path(MARKERFILL_TEST_DATA_DIR),
                                           std::filesystem::path(MARKERFILL_SHARED_DATA_DIR)}) {
    const std::filesystem::path path = dir / "btk_optitrack_mocap36.c3d";
    if (!std::filesystem::exists(path)) continue;  // the shared folder is optional
    SCOPED_TRACE(path.string());
    const formats::Result<formats::Trial> input = formats::read_trial(path);
    ASSERT_TRUE(input.ok());
    const Eigen::Index frames = input->frame_count();
    const Eigen::Index markers = input->marker_count();
    Eigen::Index first_empty = frames;  // start of the trailing frames with no marker seen
    while (first_empty > 0 && input->positions.row(first_empty - 1).array().isNaN().all()) {
      --first_empty;
    }
    ASSERT_LT(first_empty, frames) << "the file is expected to end in empty frames";
    for (const char* edges : {"leave", "fill"}) {
      SCOPED_TRACE(edges);
      TempDir dir_out;
      FillRequest request;
      request.edges = edges;
      const Expected<FillFileSummary, FillFileError> summary =
          fill_to(path, dir_out.path / "out.c3d", request);
      ASSERT_TRUE(summary) << summary.error().message;
      const formats::Result<formats::Trial> output = formats::read_trial(dir_out.path / "out.c3d");
      ASSERT_TRUE(output.ok());
      ASSERT_EQ(output->frame_count(), frames);
      EXPECT_TRUE(output->positions.bottomRows(frames - first_empty).array().isNaN().all());
      const std::int64_t trailing = static_cast<std::int64_t>(frames - first_empty) * markers;
      const engine::GapPolicyCounts& left = summary->gap_policy;
      if (std::string(edges) == "leave") {
        EXPECT_GE(left.edge_gap_samples, trailing);
      } else {
        EXPECT_EQ(left.edge_gap_samples, 0);
        EXPECT_GE(left.empty_frame_samples, trailing);
      }
      const std::string text = summary_text(*summary);
      EXPECT_NE(text.find(std::string("edges ") + edges + ", max gap none, " +
                          std::to_string(left.total()) + " samples left missing"),
                std::string::npos)
          << text;
    }
  }
}

// A cap on the bundled tennis serve (metres, gaps of several lengths): every longer gap stays
// missing in the written file, the shorter interior ones are filled, and the states add up.
TEST(FillFile, GapsOverTheCapStayMissingAndAreCounted) {
  const formats::Result<formats::Trial> input = formats::read_trial(tennis_nan);
  ASSERT_TRUE(input.ok());
  const double max_gap_s = 0.1;
  const auto cap_frames = static_cast<Eigen::Index>(std::floor(max_gap_s * input->rate_hz + 1e-9));
  TempDir dir;
  FillRequest request;
  request.max_gap_s = max_gap_s;
  const Expected<FillFileSummary, FillFileError> summary =
      fill_to(tennis_nan, dir.path / "out.csv", request);
  ASSERT_TRUE(summary) << summary.error().message;
  const formats::Result<formats::Trial> output = formats::read_trial(dir.path / "out.csv");
  ASSERT_TRUE(output.ok());
  const Eigen::Index frames = input->frame_count();
  const Eigen::Index markers = input->marker_count();
  std::int64_t longer = 0, edge = 0, filled = 0;
  for (Eigen::Index k = 0; k < markers; ++k) {
    for (Eigen::Index t = 0; t < frames;) {
      if (engine::marker_observed(input->positions, t, k)) {
        ++t;
        continue;
      }
      Eigen::Index end = t;
      while (end < frames && !engine::marker_observed(input->positions, end, k)) ++end;
      const bool at_edge = t == 0 || end == frames;
      const bool keep_missing = at_edge || end - t > cap_frames;
      for (Eigen::Index g = t; g < end; ++g) {
        EXPECT_EQ(engine::marker_observed(output->positions, g, k), !keep_missing)
            << "marker " << k << " frame " << g << " gap " << end - t;
      }
      (at_edge ? edge : keep_missing ? longer : filled) += end - t;
      t = end;
    }
  }
  EXPECT_GT(longer, 0);
  EXPECT_GT(filled, 0);
  EXPECT_EQ(summary->gap_policy.edge_gap_samples, edge);
  EXPECT_EQ(summary->gap_policy.long_gap_samples, longer);
  EXPECT_EQ(summary->report.filled_samples, filled);
  EXPECT_EQ(summary->report.unfillable_samples, 0);
  EXPECT_NE(summary_text(*summary).find("max gap 0.1 s"), std::string::npos);

  // Without a rate the cap cannot be converted: refused before any fill.
  const Expected<FillPlan, Error> plan = request.validate();
  ASSERT_TRUE(plan);
  EXPECT_FALSE(plan->gap_policy(0.0));
}

// The streaming computation is markerfilld's: no gap policy with a lag.
TEST(FillRequest, GapPolicyIsRefusedWithALag) {
  FillRequest request;
  request.lag_frames = 10;
  ASSERT_TRUE(request.validate());
  EXPECT_FALSE(request.validate()->gap_policy_applies);
  request.edges = "leave";
  EXPECT_FALSE(request.validate());
  request.edges.reset();
  request.max_gap_s = 0.5;
  EXPECT_FALSE(request.validate());
  request.lag_frames.reset();
  EXPECT_TRUE(request.validate());
  request.edges = "sometimes";
  EXPECT_FALSE(request.validate());
  request.edges.reset();
  request.max_gap_s = -1.0;
  EXPECT_FALSE(request.validate());
}

// --rate: a CSV without a time column gets the given rate (so a cap in seconds applies and a
// C3D can be written); without it, C3D output is refused before the fill (exit 2).
TEST(FillFile, RateForInputsThatStateNone) {
  const std::filesystem::path csv =
      std::filesystem::path(MARKERFILL_TEST_DATA_DIR) / "mogapfill_gait-raw.csv";
  TempDir dir;
  FillFileRequest request;
  request.input = csv.string();
  request.output = (dir.path / "out.c3d").string();
  const Expected<FillFileSummary, FillFileError> refused = fill_file(request, FillFileEvents{});
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().kind, FillFileError::Kind::usage);
  EXPECT_NE(refused.error().message.find("--rate"), std::string::npos);
  EXPECT_FALSE(std::filesystem::exists(request.output));

  request.rate_hz = 60.0;
  request.fill.max_gap_s = 0.05;
  const Expected<FillFileSummary, FillFileError> filled = fill_file(request, FillFileEvents{});
  ASSERT_TRUE(filled) << filled.error().message;
  const formats::Result<formats::Trial> back = formats::read_trial(request.output);
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->rate_hz, 60.0);

  request.rate_hz = -1.0;
  const Expected<FillFileSummary, FillFileError> bad = fill_file(request, FillFileEvents{});
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().kind, FillFileError::Kind::usage);
}

// A filled metre trial written as CSV states its unit, and reads back in metres, its observed
// samples exactly the input's numbers. The input is the tennis serve as a metre TRC with 6
// decimals, as such files are written (x * 1000 / 1000 differs from x for some of those).
TEST(FillFile, CsvOutputOfAMetreTrialReadsBackInMetres) {
  TempDir dir;
  formats::Result<formats::Trial> c3d = formats::read_trial(tennis_nan);
  ASSERT_TRUE(c3d.ok());
  c3d->positions = (c3d->positions.array() * 1e6).round() / 1e6;
  c3d->c3d_source.reset();
  const std::filesystem::path trc = dir.path / "metres.trc";
  ASSERT_TRUE(formats::write_trial(trc, *c3d).ok());
  FillFileRequest request;
  request.input = trc.string();
  request.output = (dir.path / "out.csv").string();
  request.units = "mm";  // a fallback only: the file's own statement wins
  ASSERT_TRUE(fill_file(request, FillFileEvents{}));
  const formats::Result<formats::Trial> input = formats::read_trial(trc);
  formats::ReadOptions options;
  options.fallback_units = "mm";
  const formats::Result<formats::Trial> back = formats::read_trial(request.output, options);
  ASSERT_TRUE(input.ok() && back.ok());
  EXPECT_EQ(back->units, "m");
  // Observed samples are the input's numbers exactly (not x * 1000 / 1000).
  std::int64_t observed = 0;
  for (Eigen::Index t = 0; t < input->frame_count(); ++t) {
    for (Eigen::Index c = 0; c < input->positions.cols(); ++c) {
      if (std::isnan(input->positions(t, c))) continue;
      ++observed;
      ASSERT_EQ(back->positions(t, c), input->positions(t, c)) << t << "," << c;
    }
  }
  EXPECT_GT(observed, 0);
}

// A filled TRC keeps the input's Time column, header origin values and observed numbers.
TEST(FillFile, TrcOutputKeepsTimeOriginAndObservedValues) {
  const std::filesystem::path trc =
      std::filesystem::path(MARKERFILL_TEST_DATA_DIR) / "btk_sprint-motion.trc";
  TempDir dir;
  FillFileRequest request;
  request.input = trc.string();
  request.output = (dir.path / "out.trc").string();
  ASSERT_TRUE(fill_file(request, FillFileEvents{}));
  const formats::Result<formats::Trial> before = formats::read_trial(trc);
  const formats::Result<formats::Trial> after = formats::read_trial(request.output);
  ASSERT_TRUE(before.ok() && after.ok());
  ASSERT_EQ(after->time_s.size(), before->time_s.size());
  EXPECT_EQ(after->time_s, before->time_s);
  EXPECT_EQ(after->first_frame, before->first_frame);
  EXPECT_EQ(after->trc_origin.orig_data_start_frame, before->trc_origin.orig_data_start_frame);
  EXPECT_EQ(after->trc_origin.camera_rate_hz, before->trc_origin.camera_rate_hz);
  EXPECT_EQ(after->trc_origin.orig_frame_count, before->trc_origin.orig_frame_count);
  const Eigen::ArrayXXd a = before->positions.array();
  const Eigen::ArrayXXd b = after->positions.array();
  EXPECT_TRUE((a.isNaN() || a == b).all());
}

}  // namespace
}  // namespace markerfill::app
