#include "fill_command.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#ifdef __GLIBC__
#include <malloc.h>
#endif
#include <functional>
#include <new>
#include <nlohmann/json.hpp>
#include <thread>
#include <vector>

#include "fill_limits.hpp"
#include "markerfill/engine/streaming_fill.hpp"
#include "markerfill/formats/trial_io.hpp"
#include "progress.hpp"
#include "trial_units.hpp"

namespace markerfill::clients {

CLI::App* add_fill_command(CLI::App& app, FillArgs& args) {
  CLI::App* fill = app.add_subcommand(
      "fill", "Fill gaps in a C3D/TRC/CSV recording (formats by file extension).");
  fill->add_option("input", args.input, "Input recording (.c3d, .trc, .csv)")->required();
  fill->add_option("output", args.output, "Output recording (.c3d, .trc, .csv)")->required();
  fill->add_option("--method", args.method,
                   "Offline gap predictor: fused (per gap the best of subspace smoother, "
                   "relational fill, spline, exemplar or their mix, by leave-out error), "
                   "relational (rigid-neighbour fill, the smoother where it cannot serve), "
                   "exemplar (nearest poses elsewhere in the trial, the smoother where it "
                   "cannot serve), or subspace (the smoother with its refinements alone)")
      ->capture_default_str()
      ->check(CLI::IsMember({"subspace", "relational", "exemplar", "fused"}));
  fill->add_option("--lag", args.lag_frames,
                   "Streaming computation with this fixed lag in frames (as markerfilld); "
                   "without it: offline, model from the whole trial, full RTS smoother")
      ->check(CLI::NonNegativeNumber);
  fill->add_option("--warmup", args.warmup_frames,
                   "With --lag: frames before the model is learned (default 2 s of frames)")
      ->check(CLI::PositiveNumber);
  CLI::Option* tol = fill->add_option("--tol", args.tol,
                                      "Rank rule: keep singular values holding >= 1-tol of "
                                      "their sum (default 0.0025)");
  CLI::Option* rank =
      fill->add_option("--rank", args.rank, "Fixed subspace rank")->check(CLI::PositiveNumber);
  tol->excludes(rank);
  rank->excludes(tol);
  fill->add_option("--sigma-r", args.sigma_r, "Measurement noise variance R = sigma_r*I, mm^2")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  fill->add_option("--training", args.training,
                   "Frames the PCA learns from: auto (complete frames when enough), complete, all")
      ->capture_default_str()
      ->check(CLI::IsMember({"auto", "complete", "all"}));
  fill->add_option("--process-noise", args.process_noise,
                   "Q from the std (as the reference code) or the variance of frame differences")
      ->capture_default_str()
      ->check(CLI::IsMember({"std", "var"}));
  fill->add_flag("--no-refit", args.no_refit,
                 "With --lag: never refit the warm-up model (as markerfilld --no-refit)");
  fill->add_option("--model-schedule", args.model_schedule,
                   "With --lag: snapshot and swap models at the frames of this schedule (JSON "
                   "from markerfill record --schedule-out) instead of the frame-count schedule, "
                   "reproducing a daemon run that postponed swaps");
  fill->add_flag("--model-estimate", args.model_estimate,
                 "Write the model estimate for observed samples too (default: keep measured)");
  fill->add_option("--units", args.units,
                   "Length unit of inputs that do not state one (CSV): mm, cm or m (default mm)");
  fill->add_flag("-q,--quiet", args.quiet, "No summary line");
  fill->add_flag("--in-place", args.in_place,
                 "Allow OUTPUT to be INPUT (written to a temporary file, then renamed over it)");
  fill->add_option("--max-memory-gib", args.max_memory_gib,
                   "Refuse inputs whose estimated memory exceeds this (0 = no cap)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  return fill;
}

engine::TaskRunner thread_task_runner() {
  return engine::run_on_threads;
}

Expected<void, Error> model_options_from(const FillArgs& args, engine::ModelOptions& model) {
  if (args.tol) {
    if (!(*args.tol > 0.0 && *args.tol < 1.0)) return Error{"--tol must be in (0, 1)"};
    model.tol = *args.tol;
  }
  if (args.rank) model.rank = *args.rank;
  model.sigma_r = args.sigma_r;
  if (args.training == "complete") model.training = engine::TrainingFrames::complete_only;
  if (args.training == "all") model.training = engine::TrainingFrames::all_frames;
  if (args.process_noise == "var") model.process_noise = engine::ProcessNoise::diff_variance;
  return {};
}

engine::StreamSettings stream_settings_from(const FillArgs& args, double rate_hz,
                                            const engine::ModelOptions& model) {
  // Exactly markerfilld's settings for a stream of this rate (refits included).
  engine::StreamSettings settings;
  settings.rate_hz = rate_hz;
  settings.lag_frames = args.lag_frames.value_or(0);
  if (args.warmup_frames) settings.warmup_frames = *args.warmup_frames;
  settings.refit = !args.no_refit;
  settings.model = model;
  settings.model_rank_given = args.tol.has_value() || args.rank.has_value();
  settings.output.keep_observed = !args.model_estimate;
  return settings;
}

std::optional<std::vector<engine::ModelSpan>> read_model_schedule(const std::string& path) {
  std::ifstream in(path);
  if (!in) return std::nullopt;
  const nlohmann::json json = nlohmann::json::parse(in, nullptr, false);
  if (json.is_discarded()) return std::nullopt;
  const nlohmann::json& spans =
      json.is_object() && json.contains("schedule") ? json["schedule"] : json;
  if (!spans.is_array()) return std::nullopt;
  std::vector<engine::ModelSpan> out;
  for (const nlohmann::json& span : spans) {
    if (!span.is_object()) return std::nullopt;
    for (const char* key : {"version", "first_frame", "snapshot_frame"}) {
      if (!span.contains(key) || !span[key].is_number_integer()) return std::nullopt;
    }
    out.push_back(engine::ModelSpan{span["version"].get<std::uint32_t>(),
                                    span["first_frame"].get<std::int64_t>(),
                                    span["snapshot_frame"].get<std::int64_t>()});
  }
  return out;
}

engine::FillResult run_fill(const engine::FrameMatrix& frames_mm, double rate_hz,
                            const FillArgs& args, const engine::ModelOptions& model,
                            engine::FillReport& report, bool show_progress) {
  engine::OutputOptions output;
  output.keep_observed = !args.model_estimate;
  if (!args.lag_frames) {
    engine::FillOptions options;
    options.model = model;
    options.output = output;
    if (args.method == "subspace") options.method = engine::FillMethod::subspace;
    if (args.method == "relational") options.method = engine::FillMethod::relational;
    if (args.method == "exemplar") options.method = engine::FillMethod::exemplar;
    if (args.rank || args.tol) options.tolerance_candidates.clear();
    options.run_tasks = thread_task_runner();
    return engine::fill_offline(frames_mm, options, &report);
  }
  const engine::StreamSettings settings = stream_settings_from(args, rate_hz, model);
  Progress progress("fill", frames_mm.rows());
  engine::StreamProgress on_progress;
  if (show_progress) {
    on_progress = [&progress](Eigen::Index done, Eigen::Index) { progress.update(done); };
  }
  engine::StreamingOptions options = engine::stream_settings(settings);
  if (!args.model_schedule.empty()) {
    // run_fill_command checked that the file reads.
    options.forced_schedule =
        read_model_schedule(args.model_schedule).value_or(std::vector<engine::ModelSpan>{});
  }
  engine::FillResult result = engine::fill_streaming(frames_mm, options, &report, on_progress);
  progress.finish();
  return result;
}

namespace {

// What the out-of-memory line says about the input (set once the input is read).
struct FillSize {
  std::int64_t frames = -1;
  std::int64_t markers = -1;
  bool pairwise_fit = true;
};

int fill_command(const FillArgs& args, FillSize& size) {
  const auto start = std::chrono::steady_clock::now();
#ifdef __GLIBC__
  // Trial-sized buffers (text, frames, results) come and go several times per fill: keep freed
  // ones in the heap for reuse instead of returning them to the system, whose fresh pages cost
  // a fault each (a large share of the fill's time on the development VM).
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
#endif
  engine::ModelOptions model;
  if (const auto problem = model_options_from(args, model); !problem) {
    std::fprintf(stderr, "markerfill fill: %s\n", problem.error().message.c_str());
    return 2;
  }
  if (!args.model_schedule.empty()) {
    if (!args.lag_frames) {
      std::fprintf(stderr, "markerfill fill: --model-schedule needs --lag\n");
      return 2;
    }
    if (!read_model_schedule(args.model_schedule)) {
      std::fprintf(stderr, "markerfill fill: %s is not a model schedule (record --schedule-out)\n",
                   args.model_schedule.c_str());
      return 2;
    }
  }
  if (std::error_code ec;
      !args.in_place && std::filesystem::equivalent(args.input, args.output, ec)) {
    std::fprintf(stderr, "markerfill fill: %s is the input file; pass --in-place to replace it\n",
                 args.output.c_str());
    return 2;
  }
  formats::ReadOptions read_options;
  read_options.fallback_units = args.units;
  formats::Result<formats::Trial> read = formats::read_trial(args.input, read_options);
  if (!read) {
    std::fprintf(stderr, "markerfill fill: %s\n", read.error().message.c_str());
    return 1;
  }
  formats::Trial trial = std::move(read).value();
  formats::Result<UnitScale> scale = unit_scale(trial, args.input);
  if (!scale) {
    std::fprintf(stderr, "markerfill fill: %s\n", scale.error().message.c_str());
    return 1;
  }
  if (scale->assumed) {
    std::fprintf(stderr, "markerfill fill: %s states no length unit; assuming mm (use --units)\n",
                 args.input.c_str());
    trial.units = scale->units;
  }

  size = FillSize{trial.frame_count(), trial.marker_count(),
                  fit_uses_pairwise_moments(trial.positions, model)};
  if (const auto too_large = check_fill_size(trial.frame_count(), trial.marker_count(),
                                             size.pairwise_fit, args.max_memory_gib);
      !too_large) {
    std::fprintf(stderr, "markerfill fill: %s: %s\n", args.input.c_str(),
                 too_large.error().message.c_str());
    return 1;
  }
  if (trial.marker_count() > slow_fit_markers && !args.quiet) {
    std::fprintf(stderr,
                 "markerfill fill: %lld markers: the model fit is O(markers^3) and may take "
                 "minutes\n",
                 static_cast<long long>(trial.marker_count()));
  }
  // Millimetre input is filled in place of a scaled copy (a trial-sized buffer less to touch).
  const bool in_mm = scale->mm_per_unit == 1.0;
  engine::FrameMatrix scaled;
  if (!in_mm) scaled = trial.positions * scale->mm_per_unit;
  engine::FillReport report;
  engine::FillResult result =
      run_fill(in_mm ? trial.positions : scaled, trial.rate_hz, args, model, report, !args.quiet);

  if (in_mm) {
    trial.positions = std::move(result.positions);
    trial.sd = std::move(result.sd);
  } else {
    trial.positions = result.positions / scale->mm_per_unit;
    trial.sd = result.sd / scale->mm_per_unit;
  }
  trial.states = std::move(result.states);
  trial.predictors = std::move(result.predictors);
  formats::Result<void> written = formats::write_trial(args.output, trial);
  if (!written) {
    std::fprintf(stderr, "markerfill fill: %s\n", written.error().message.c_str());
    return 1;
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!args.quiet) {
    const std::string mode = args.lag_frames ? "lag " + std::to_string(*args.lag_frames) + " frames"
                                             : "offline " + args.method;
    const std::string model_text = report.model ? "rank " + std::to_string(report.model->rank()) +
                                                      " (" + report.model->training_source + ")"
                                                : std::string("no model");
    std::fprintf(stderr,
                 "markerfill fill: %lld frames, %lld markers, %lld samples filled, %lld "
                 "unfillable, %s, %s, %.3f s\n",
                 static_cast<long long>(trial.frame_count()),
                 static_cast<long long>(trial.marker_count()),
                 static_cast<long long>(report.filled_samples),
                 static_cast<long long>(report.unfillable_samples), model_text.c_str(),
                 mode.c_str(), seconds);
  }
  return 0;
}

}  // namespace

int run_fill_command(const FillArgs& args) {
  FillSize size;
  try {
    return fill_command(args, size);
  } catch (const std::bad_alloc&) {
    // The unwinding has freed the fill's buffers; the line is formatted in a fixed buffer all
    // the same. Nothing else is printed after it (the summary line is after the write).
    char line[512];
    if (size.frames >= 0) {
      std::snprintf(line, sizeof line,
                    "%lld frames x %lld markers: out of memory (estimated %.1f GiB; "
                    "--max-memory-gib sets the cap)",
                    static_cast<long long>(size.frames), static_cast<long long>(size.markers),
                    estimate_fill_bytes(size.frames, size.markers, size.pairwise_fit) /
                        (1024.0 * 1024.0 * 1024.0));
    } else {
      std::snprintf(line, sizeof line, "out of memory reading the input");
    }
    std::fprintf(stderr, "markerfill fill: %s: %s\n", args.input.c_str(), line);
    return 1;
  }
}

}  // namespace markerfill::clients
