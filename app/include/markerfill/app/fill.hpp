#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include "markerfill/app/fill_request.hpp"
#include "markerfill/common/expected.hpp"
#include "markerfill/engine/offline_filler.hpp"
#include "markerfill/engine/streaming_fill.hpp"
#include "markerfill/engine/streaming_filler.hpp"

namespace markerfill::app {

// Runs the engine's independent tasks on one std::thread each (the first on the caller's),
// joining every thread before it rethrows a task's exception (engine::run_on_threads).
engine::TaskRunner thread_task_runner();

// The streaming settings of `fill --lag` (= markerfilld's for the stream), from the plan.
[[nodiscard]] engine::StreamSettings stream_settings_from(const FillPlan& plan, double rate_hz);
// The StreamingOptions `fill --lag` (and markerfilld) use for a stream of this rate.
[[nodiscard]] engine::StreamingOptions streaming_options(const FillPlan& plan, double rate_hz);

// Frames done of a total, while the streaming computation runs.
using FillProgress = std::function<void(std::int64_t done, std::int64_t total)>;

// The filler on a trial already in millimetres: offline (then the plan's gap policy, its
// counts in `policy_counts` when given), or the streaming computation when the request has a
// lag. Returns the filled result (positions in mm); fails only when the gap cap needs a rate
// the trial does not have.
[[nodiscard]] Expected<engine::FillResult, Error> fill_frames(
    const engine::FrameMatrix& frames_mm, double rate_hz, const FillPlan& plan,
    engine::FillReport& report, const FillProgress& progress = {},
    engine::GapPolicyCounts* policy_counts = nullptr);

struct ScaledFill {
  engine::FillResult result;  // positions and sd in the input's unit
  engine::FillReport report;
  engine::GapPolicyCounts gap_policy;  // samples the gap policy left missing
};

// fill_frames on positions in `units` ("" = mm): scaled to mm, filled, scaled back. Fails for
// an unknown unit (the message names `source`).
[[nodiscard]] Expected<ScaledFill, Error> fill_positions(
    const Eigen::Ref<const engine::FrameMatrix>& positions, double rate_hz,
    const std::string& units, const FillPlan& plan, const std::string& source);

// --- the fill of a file (`markerfill fill INPUT OUTPUT`) --------------------------------------

struct FillFileRequest {
  std::string input;
  std::string output;
  bool in_place = false;          // allow OUTPUT to be INPUT (replaced atomically)
  std::string units;              // length unit of inputs that do not state one (CSV)
  std::optional<double> rate_hz;  // frame rate of inputs that do not state one (CSV, some TRC)
  FillRequest fill;
  bool parallel = true;  // the fill's independent parts on threads of their own (else one)
};

// Why a file fill stopped: `usage` for a bad request (exit 2), `io` for what the files or the
// machine refused (exit 1). The message is one line.
struct FillFileError {
  enum class Kind { usage, io } kind = Kind::io;
  std::string message;
};

struct FillFileSummary {
  std::int64_t frames = 0;
  std::int64_t markers = 0;
  engine::FillReport report;
  engine::GapPolicyCounts gap_policy;  // samples the gap policy left missing
  std::string mode;                    // "offline fused", "lag 30 frames"
  std::string gap_policy_text;         // FillPlan::gap_policy_text
  bool gap_policy_applies = true;      // false for the streaming computation
};

// What the fill says while it runs (each may be empty).
struct FillFileEvents {
  std::function<void(const std::string& line)> warning;  // one line, no prefix
  std::function<void(const std::string& line)> notice;   // informational (the CLI's -q drops it)
  FillProgress progress;  // frames done (the streaming computation only)
  // The step starting now: "reading", "filling", "writing" (the offline fill reports no
  // frames done, so this is its progress).
  std::function<void(const std::string& step)> stage;
};

// Reads, checks the size cap, fills and writes. An out-of-memory during the fill is an `io`
// error naming the size and the estimate (the fill's buffers are freed by then).
[[nodiscard]] Expected<FillFileSummary, FillFileError> fill_file(const FillFileRequest& request,
                                                                 const FillFileEvents& events);

// "N frames, M markers, F samples filled, U unfillable, rank R (source), offline fused, edges
// leave, max gap none, L samples left missing (E in edge gaps, G in longer gaps, Z in frames
// with no marker seen)", the summary line's words before the time (the streaming computation
// ends at its mode: it fills every gap).
[[nodiscard]] std::string summary_text(const FillFileSummary& summary);

}  // namespace markerfill::app
