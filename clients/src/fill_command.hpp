#pragma once

#include <CLI/CLI.hpp>
#include <optional>
#include <string>

#include "markerfill/common/expected.hpp"
#include "markerfill/engine/offline_filler.hpp"
#include "markerfill/engine/streaming_fill.hpp"
#include "markerfill/engine/streaming_filler.hpp"
#include "markerfill/formats/trial.hpp"

namespace markerfill::clients {

struct FillArgs {
  std::string input;
  std::string output;
  std::string method = "fused";       // offline: subspace | relational | fused
  std::optional<long> lag_frames;     // set: the streaming computation
  std::optional<long> warmup_frames;  // default: 2 s of frames (240 when the rate is unknown)
  std::optional<double> tol;
  std::optional<long> rank;
  double sigma_r = 1e-3;              // mm²
  std::string training = "auto";      // auto | complete | all
  std::string process_noise = "std";  // std | var
  bool model_estimate = false;        // output the model estimate for observed samples too
  bool no_refit = false;              // with --lag: keep the warm-up model (markerfilld --no-refit)
  std::string model_schedule;         // with --lag: replay this schedule (record --schedule-out)
  std::string units;                  // for files without units (CSV)
  bool quiet = false;
  bool in_place = false;        // allow OUTPUT to be INPUT (replaced atomically)
  double max_memory_gib = 4.0;  // input size cap (fill_limits.hpp); 0 = none
};

CLI::App* add_fill_command(CLI::App& app, FillArgs& args);

// Runs the engine's independent tasks on one std::thread each (the first on the caller's),
// joining every thread before it rethrows a task's exception (engine::run_on_threads).
engine::TaskRunner thread_task_runner();

// Engine options from the command line (shared with `evaluate`). Errors are one line.
Expected<void, Error> model_options_from(const FillArgs& args, engine::ModelOptions& model);

// Runs the filler on a trial already in millimetres: offline, or the streaming computation when
// args.lag_frames is set. Returns the filled result (positions in mm).
// The streaming settings of `fill --lag` (= markerfilld's for the stream), from the flags.
engine::StreamSettings stream_settings_from(const FillArgs& args, double rate_hz,
                                            const engine::ModelOptions& model);

// A model schedule file of `markerfill record --schedule-out` ({"schedule": [...]}, or the bare
// array of {"version", "first_frame", "snapshot_frame"}); std::nullopt when it does not read.
std::optional<std::vector<engine::ModelSpan>> read_model_schedule(const std::string& path);

engine::FillResult run_fill(const engine::FrameMatrix& frames_mm, double rate_hz,
                            const FillArgs& args, const engine::ModelOptions& model,
                            engine::FillReport& report, bool show_progress);

int run_fill_command(const FillArgs& args);

}  // namespace markerfill::clients
