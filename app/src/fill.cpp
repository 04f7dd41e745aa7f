#include "markerfill/app/fill.hpp"

#include <cctype>
#include <cstdio>
#include <filesystem>
#include <new>
#include <utility>

#include "markerfill/app/fill_limits.hpp"
#include "markerfill/app/trial_units.hpp"
#include "markerfill/formats/trial_io.hpp"

namespace markerfill::app {

engine::TaskRunner thread_task_runner() {
  return engine::run_on_threads;
}

engine::StreamSettings stream_settings_from(const FillPlan& plan, double rate_hz) {
  // Exactly markerfilld's settings for a stream of this rate (refits included).
  const FillRequest& request = plan.request;
  engine::StreamSettings settings;
  settings.rate_hz = rate_hz;
  settings.lag_frames = request.lag_frames.value_or(0);
  if (request.warmup_frames) settings.warmup_frames = *request.warmup_frames;
  settings.refit = !request.no_refit;
  settings.model = plan.model;
  settings.model_rank_given = request.tol.has_value() || request.rank.has_value();
  settings.output.keep_observed = !request.model_estimate;
  return settings;
}

engine::StreamingOptions streaming_options(const FillPlan& plan, double rate_hz) {
  return engine::stream_settings(stream_settings_from(plan, rate_hz));
}

Expected<engine::FillResult, Error> fill_frames(const engine::FrameMatrix& frames_mm,
                                                double rate_hz, const FillPlan& plan,
                                                engine::FillReport& report,
                                                const FillProgress& progress,
                                                engine::GapPolicyCounts* policy_counts) {
  const FillRequest& request = plan.request;
  if (!request.lag_frames) {
    const Expected<engine::GapPolicy, Error> policy = plan.gap_policy(rate_hz);
    if (!policy) return policy.error();
    engine::FillOptions options;
    options.model = plan.model;
    options.output.keep_observed = !request.model_estimate;
    options.method = plan.method;
    if (request.rank || request.tol) options.tolerance_candidates.clear();
    if (plan.parallel) options.run_tasks = thread_task_runner();
    engine::FillResult result = engine::fill_offline(frames_mm, options, &report);
    const engine::GapPolicyCounts counts =
        engine::apply_gap_policy(frames_mm, *policy, result, &report);
    if (policy_counts != nullptr) *policy_counts = counts;
    return result;
  }
  engine::StreamProgress on_progress;
  if (progress) {
    on_progress = [&progress](Eigen::Index done, Eigen::Index total) { progress(done, total); };
  }
  engine::StreamingOptions options = streaming_options(plan, rate_hz);
  options.forced_schedule = plan.schedule;
  return engine::fill_streaming(frames_mm, options, &report, on_progress);
}

namespace {

// Copies the observed samples of `input` into `result` bit for bit (after a unit round trip).
void restore_observed(const Eigen::Ref<const engine::FrameMatrix>& input,
                      engine::FillResult& result) {
  const Eigen::Index markers = result.marker_count();
  for (Eigen::Index t = 0; t < result.frame_count(); ++t) {
    for (Eigen::Index k = 0; k < markers; ++k) {
      if (result.states[static_cast<std::size_t>(t * markers + k)] ==
          engine::SampleState::observed) {
        result.positions.block<1, 3>(t, 3 * k) = input.block<1, 3>(t, 3 * k);
      }
    }
  }
}

}  // namespace

Expected<ScaledFill, Error> fill_positions(const Eigen::Ref<const engine::FrameMatrix>& positions,
                                           double rate_hz, const std::string& units,
                                           const FillPlan& plan, const std::string& source) {
  const formats::Result<UnitScale> scale = unit_scale(units, source);
  if (!scale) return Error{scale.error().message};
  const engine::FrameMatrix frames_mm = positions * scale->mm_per_unit;
  ScaledFill out;
  Expected<engine::FillResult, Error> filled =
      fill_frames(frames_mm, rate_hz, plan, out.report, {}, &out.gap_policy);
  if (!filled) return filled.error();
  out.result = std::move(filled).value();
  out.result.positions /= scale->mm_per_unit;
  out.result.sd /= scale->mm_per_unit;
  if (!plan.request.model_estimate) restore_observed(positions, out.result);
  return out;
}

namespace {

// What the out-of-memory line says about the input (set once the input is read).
struct FillSize {
  std::int64_t frames = -1;
  std::int64_t markers = -1;
  bool pairwise_fit = true;
};

bool writes_c3d(const std::string& path) {
  std::string extension = std::filesystem::path(path).extension().string();
  for (char& c : extension) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return extension == ".c3d";
}

FillFileError usage_error(std::string message) {
  return FillFileError{FillFileError::Kind::usage, std::move(message)};
}
FillFileError io_error(std::string message) {
  return FillFileError{FillFileError::Kind::io, std::move(message)};
}

Expected<FillFileSummary, FillFileError> fill_file_sized(const FillFileRequest& request,
                                                         const FillFileEvents& events,
                                                         FillSize& size) {
  Expected<FillPlan, Error> validated = request.fill.validate();
  if (!validated) return usage_error(validated.error().message);
  FillPlan& plan = *validated;
  plan.parallel = request.parallel;
  if (std::error_code ec;
      !request.in_place && std::filesystem::equivalent(request.input, request.output, ec)) {
    return usage_error(request.output + " is the input file; pass --in-place to replace it");
  }
  if (request.rate_hz && !(*request.rate_hz > 0.0 && *request.rate_hz < 1e9)) {
    return usage_error("--rate must be a number of frames per second > 0");
  }
  formats::ReadOptions read_options;
  read_options.fallback_units = request.units;
  read_options.fallback_rate_hz = request.rate_hz.value_or(0.0);
  if (events.stage)
    events.stage("reading " + std::filesystem::path(request.input).filename().string());
  formats::Result<formats::Trial> read = formats::read_trial(request.input, read_options);
  if (!read) return io_error(read.error().message);
  formats::Trial trial = std::move(read).value();
  if (trial.rate_hz == 0.0 && writes_c3d(request.output)) {
    return usage_error(request.input +
                       " states no frame rate and a C3D needs one (give --rate HZ)");
  }
  formats::Result<UnitScale> scale = unit_scale(trial, request.input);
  if (!scale) return io_error(scale.error().message);
  if (scale->assumed) {
    if (events.warning) {
      events.warning(request.input + " states no length unit; assuming mm (use --units)");
    }
    trial.units = scale->units;
  }

  size = FillSize{trial.frame_count(), trial.marker_count(),
                  fit_uses_pairwise_moments(trial.positions, plan.model)};
  if (const auto too_large = check_fill_size(trial.frame_count(), trial.marker_count(),
                                             size.pairwise_fit, request.fill.max_memory_gib);
      !too_large) {
    return io_error(request.input + ": " + too_large.error().message);
  }
  if (trial.marker_count() > slow_fit_markers && events.notice) {
    events.notice(std::to_string(trial.marker_count()) +
                  " markers: the model fit is O(markers^3) and may take minutes");
  }
  // Millimetre input is filled in place of a scaled copy (a trial-sized buffer less to touch).
  const bool in_mm = scale->mm_per_unit == 1.0;
  engine::FrameMatrix scaled;
  if (!in_mm) scaled = trial.positions * scale->mm_per_unit;
  FillFileSummary summary;
  if (events.stage) {
    events.stage(
        "filling " + std::to_string(trial.frame_count()) + " frames x " +
        std::to_string(trial.marker_count()) + " markers" +
        (request.fill.lag_frames ? std::string() : " (offline " + request.fill.method + ")"));
  }
  Expected<engine::FillResult, Error> filled =
      fill_frames(in_mm ? trial.positions : scaled, trial.rate_hz, plan, summary.report,
                  events.progress, &summary.gap_policy);
  if (!filled) return io_error(request.input + ": " + filled.error().message);
  engine::FillResult result = std::move(filled).value();

  if (in_mm) {
    trial.positions = std::move(result.positions);
    trial.sd = std::move(result.sd);
  } else {
    // Observed samples come back from the input itself: x * 1000 / 1000 can differ from x in
    // the last digit.
    if (!request.fill.model_estimate) {
      result.positions /= scale->mm_per_unit;
      restore_observed(trial.positions, result);
      trial.positions = std::move(result.positions);
    } else {
      trial.positions = result.positions / scale->mm_per_unit;
    }
    trial.sd = result.sd / scale->mm_per_unit;
  }
  trial.states = std::move(result.states);
  trial.predictors = std::move(result.predictors);
  if (events.stage)
    events.stage("writing " + std::filesystem::path(request.output).filename().string());
  formats::Result<void> written = formats::write_trial(request.output, trial);
  if (!written) return io_error(written.error().message);
  summary.frames = trial.frame_count();
  summary.markers = trial.marker_count();
  summary.mode = request.fill.lag_frames
                     ? "lag " + std::to_string(*request.fill.lag_frames) + " frames"
                     : "offline " + request.fill.method;
  summary.gap_policy_text = plan.gap_policy_text();
  summary.gap_policy_applies = plan.gap_policy_applies;
  return summary;
}

}  // namespace

Expected<FillFileSummary, FillFileError> fill_file(const FillFileRequest& request,
                                                   const FillFileEvents& events) {
  FillSize size;
  try {
    return fill_file_sized(request, events, size);
  } catch (const std::bad_alloc&) {
    // The unwinding has freed the fill's buffers; the line is formatted in a fixed buffer.
    char line[512];
    if (size.frames >= 0) {
      std::snprintf(line, sizeof line,
                    "%s: %lld frames x %lld markers: out of memory (estimated %.1f GiB; "
                    "--max-memory-gib sets the cap)",
                    request.input.c_str(), static_cast<long long>(size.frames),
                    static_cast<long long>(size.markers),
                    estimate_fill_bytes(size.frames, size.markers, size.pairwise_fit) /
                        (1024.0 * 1024.0 * 1024.0));
    } else {
      std::snprintf(line, sizeof line, "%s: out of memory reading the input",
                    request.input.c_str());
    }
    return io_error(line);
  }
}

std::string summary_text(const FillFileSummary& summary) {
  const engine::FillReport& report = summary.report;
  const std::string model_text = report.model ? "rank " + std::to_string(report.model->rank()) +
                                                    " (" + report.model->training_source + ")"
                                              : std::string("no model");
  std::string text = std::to_string(summary.frames) + " frames, " +
                     std::to_string(summary.markers) + " markers, " +
                     std::to_string(report.filled_samples) + " samples filled, " +
                     std::to_string(report.unfillable_samples) + " unfillable, " + model_text +
                     ", " + summary.mode;
  if (!summary.gap_policy_applies) return text;
  const engine::GapPolicyCounts& left = summary.gap_policy;
  return text + ", " + summary.gap_policy_text + ", " + std::to_string(left.total()) +
         " samples left missing (" + std::to_string(left.edge_gap_samples) + " in edge gaps, " +
         std::to_string(left.long_gap_samples) + " in longer gaps, " +
         std::to_string(left.empty_frame_samples) + " in frames with no marker seen)";
}

}  // namespace markerfill::app
