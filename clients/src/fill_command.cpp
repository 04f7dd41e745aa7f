#include "fill_command.hpp"

#include <chrono>
#include <cstdio>
#ifdef __GLIBC__
#include <malloc.h>
#endif

#include "markerfill/app/batch.hpp"
#include "markerfill/app/fill.hpp"
#include "progress.hpp"

namespace markerfill::clients {

CLI::App* add_fill_command(CLI::App& app, FillArgs& args) {
  CLI::App* fill = app.add_subcommand(
      "fill",
      "Fill gaps in a C3D/TRC/CSV recording or a Nexus CSV / QTM TSV / Motive CSV export "
      "(format by content, else extension; docs/formats.md), or with --batch in "
      "every recording of a manifest.");
  fill->add_option("input", args.input, "Input recording (.c3d, .trc, .csv, .tsv)");
  fill->add_option("output", args.output, "Output recording (.c3d, .trc, .csv, .tsv)");
  CLI::Option* batch = fill->add_option(
      "--batch", args.batch,
      "Fill many trials: MANIFEST is a file of input paths (one a line, relative to its "
      "folder) or a folder of .c3d/.trc/.csv/.tsv files; needs --out-dir (docs/batch.md)");
  fill->add_option("--out-dir", args.out_dir,
                   "With --batch: the folder of the outputs and of markerfill-batch.json")
      ->needs(batch);
  fill->add_option("--out-ext", args.out_ext,
                   "With --batch: the outputs' extension (default: the input's)")
      ->needs(batch);
  fill->add_option("--jobs", args.jobs,
                   "With --batch: trials filled at once (default: the core count; each on one "
                   "thread when more than one)")
      ->check(CLI::PositiveNumber)
      ->needs(batch);
  fill->add_option("--shard", args.shard,
                   "With --batch: fill the I-th (0-based) of N interleaved slices of the sorted "
                   "manifest; default from SLURM_ARRAY_TASK_* or JOB_COMPLETION_INDEX with "
                   "MARKERFILL_SHARD_COUNT")
      ->needs(batch);
  fill->add_option("--method", args.request.method,
                   "Offline gap predictor: fused (per gap the best of subspace smoother, "
                   "relational fill, spline, exemplar or their mix, by leave-out error), "
                   "relational (rigid-neighbour fill, the smoother where it cannot serve), "
                   "exemplar (nearest poses elsewhere in the trial, the smoother where it "
                   "cannot serve), or subspace (the smoother with its refinements alone)")
      ->capture_default_str()
      ->check(CLI::IsMember(app::fill_method_names()));
  fill->add_option("--lag", args.request.lag_frames,
                   "Streaming computation with this fixed lag in frames (as markerfilld); "
                   "without it: offline, model from the whole trial, full RTS smoother")
      ->check(CLI::NonNegativeNumber);
  fill->add_option("--warmup", args.request.warmup_frames,
                   "With --lag: frames before the model is learned (default 2 s of frames)")
      ->check(CLI::PositiveNumber);
  CLI::Option* tol = fill->add_option("--tol", args.request.tol,
                                      "Rank rule: keep singular values holding >= 1-tol of "
                                      "their sum (default 0.0025)");
  CLI::Option* rank = fill->add_option("--rank", args.request.rank, "Fixed subspace rank")
                          ->check(CLI::PositiveNumber);
  tol->excludes(rank);
  rank->excludes(tol);
  fill->add_option("--sigma-r", args.request.sigma_r,
                   "Measurement noise variance R = sigma_r*I, mm^2")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  fill->add_option("--training", args.request.training,
                   "Frames the PCA learns from: auto (complete frames when enough), complete, all")
      ->capture_default_str()
      ->check(CLI::IsMember({"auto", "complete", "all"}));
  fill->add_option("--process-noise", args.request.process_noise,
                   "Q from the std (as the reference code) or the variance of frame differences")
      ->capture_default_str()
      ->check(CLI::IsMember({"std", "var"}));
  fill->add_flag("--no-refit", args.request.no_refit,
                 "With --lag: never refit the warm-up model (as markerfilld --no-refit)");
  fill->add_option("--model-schedule", args.request.model_schedule,
                   "With --lag: snapshot and swap models at the frames of this schedule (JSON "
                   "from markerfill record --schedule-out) instead of the frame-count schedule, "
                   "reproducing a daemon run that postponed swaps");
  fill->add_flag("--model-estimate", args.request.model_estimate,
                 "Write the model estimate for observed samples too (default: keep measured)");
  fill->add_option("--units", args.units,
                   "Length unit of inputs that do not state one (CSV): mm, cm or m (default mm)");
  fill->add_option("--max-gap", args.request.max_gap_s,
                   "Offline: gaps longer than this many seconds stay missing (counted in the "
                   "summary line; default: no cap)")
      ->check(CLI::PositiveNumber);
  fill->add_option("--edges", args.request.edges,
                   "Offline: gaps touching the start or end of the trial are filled "
                   "(extrapolated) or left missing (default leave)")
      ->check(CLI::IsMember({"fill", "leave"}));
  fill->add_option("--rate", args.rate_hz,
                   "Frame rate in Hz of inputs that do not state one (CSV); never overrides a "
                   "rate the file states")
      ->check(CLI::PositiveNumber);
  fill->add_flag("-q,--quiet", args.quiet, "No summary line");
  fill->add_flag("--in-place", args.in_place,
                 "Allow OUTPUT to be INPUT (written to a temporary file, then renamed over it)");
  fill->add_option("--max-memory-gib", args.request.max_memory_gib,
                   "Refuse inputs whose estimated memory exceeds this (0 = no cap)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  return fill;
}

namespace {

int run_batch(const FillArgs& args) {
  const auto print = [](const std::string& line) {
    std::fprintf(stderr, "markerfill fill: %s\n", line.c_str());
  };
  if (!args.input.empty() || args.in_place) {
    print("--batch takes no INPUT OUTPUT and no --in-place");
    return 2;
  }
  app::BatchRequest request;
  request.manifest = args.batch;
  request.out_dir = args.out_dir;
  request.out_ext = args.out_ext;
  request.jobs = args.jobs;
  request.units = args.units;
  request.rate_hz = args.rate_hz;
  request.fill = args.request;
  if (!args.shard.empty()) {
    const Expected<app::Shard, Error> shard = app::parse_shard(args.shard);
    if (!shard) {
      print(shard.error().message);
      return 2;
    }
    request.shard = *shard;
  } else {
    const Expected<std::optional<app::Shard>, Error> shard =
        app::shard_from_env(app::process_env());
    if (!shard) {
      print(shard.error().message);
      return 2;
    }
    if (*shard) request.shard = **shard;
  }
  Progress progress("batch", 0, "trials");
  app::BatchEvents events;
  events.warning = print;
  events.finished = [&](const app::BatchTrial& trial, std::int64_t done, std::int64_t total) {
    if (trial.status == app::BatchTrial::Status::failed) {
      progress.print_line("markerfill fill: failed: " + trial.error);
    }
    if (!args.quiet) progress.update(done, total);
  };
  const Expected<app::BatchSummary, app::BatchError> summary = app::fill_batch(request, events);
  progress.finish();
  if (!summary) {
    print(summary.error().message);
    return summary.error().kind == app::FillFileError::Kind::usage ? 2 : 1;
  }
  if (!args.quiet) std::fputs(app::batch_table(*summary).c_str(), stderr);
  return summary->count(app::BatchTrial::Status::failed) > 0 ? 1 : 0;
}

}  // namespace

int run_fill_command(const FillArgs& args) {
  const auto start = std::chrono::steady_clock::now();
#ifdef __GLIBC__
  // Trial-sized buffers (text, frames, results) come and go several times per fill: keep freed
  // ones in the heap for reuse instead of returning them to the system, whose fresh pages cost
  // a fault each (a large share of the fill's time on the development VM).
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
#endif
  if (!args.batch.empty()) return run_batch(args);
  if (args.input.empty() || args.output.empty()) {
    std::fprintf(stderr, "markerfill fill: give INPUT OUTPUT, or --batch MANIFEST --out-dir DIR\n");
    return 2;
  }
  app::FillFileRequest request;
  request.input = args.input;
  request.output = args.output;
  request.in_place = args.in_place;
  request.units = args.units;
  request.rate_hz = args.rate_hz;
  request.fill = args.request;
  // -q: no progress either (it is drawn only when stderr is a terminal).
  Progress progress("markerfill fill", 0, "frames");
  const auto print = [&progress](const std::string& line) {
    progress.print_line("markerfill fill: " + line);
  };
  app::FillFileEvents events;
  events.warning = print;
  if (!args.quiet) events.notice = print;
  if (!args.quiet) {
    events.progress = [&progress](std::int64_t done, std::int64_t total) {
      progress.update(done, total);
    };
    events.stage = [&progress](const std::string& step) { progress.stage(step); };
  }
  const Expected<app::FillFileSummary, app::FillFileError> filled = app::fill_file(request, events);
  progress.finish();
  if (!filled) {
    print(filled.error().message);
    return filled.error().kind == app::FillFileError::Kind::usage ? 2 : 1;
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!args.quiet) {
    std::fprintf(stderr, "markerfill fill: %s, %.3f s\n", app::summary_text(*filled).c_str(),
                 seconds);
  }
  return 0;
}

}  // namespace markerfill::clients
