#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "markerfill/app/evaluation_methods.hpp"
#include "markerfill/app/evaluation_metrics.hpp"
#include "markerfill/app/gap_simulation.hpp"
#include "markerfill/common/expected.hpp"
#include "markerfill/engine/types.hpp"

namespace markerfill::app {

// A gap length as given: frames, or seconds (converted with each file's rate).
struct GapLengthSpec {
  std::string label;  // as written, e.g. "60" or "0.5s"
  double value = 0.0;
  bool seconds = false;
  // Frames for a trial at rate_hz (>= 1).
  [[nodiscard]] Eigen::Index frames(double rate_hz) const;
};

// A hidden-marker condition: k markers, or a blackout (every marker).
struct MarkerSpec {
  std::string label;       // "1", "3", "all"
  Eigen::Index count = 0;  // 0 = blackout
};

// Parsers for the list options; the error is one line.
Expected<void, Error> parse_gap_lengths(const std::string& text, std::vector<GapLengthSpec>& out);
Expected<void, Error> parse_marker_specs(const std::string& text, std::vector<MarkerSpec>& out);
Expected<void, Error> parse_method_list(const std::string& text, std::vector<std::string>& out);

// A trial to evaluate on, in mm.
struct EvaluationTrial {
  std::string name;
  engine::FrameMatrix frames_mm;
  double rate_hz = 0.0;  // 0 = unknown (120 Hz assumed, as the daemon does)
};

struct EvaluationConfig {
  std::vector<GapLengthSpec> gaps;
  std::vector<MarkerSpec> markers;
  std::vector<std::string> methods;
  long repeats = 50;
  std::uint64_t seed = 1;
  std::size_t gaps_per_trial = 0;
  // Repeats done of the total, as the evaluation goes (empty: not told).
  std::function<void(std::int64_t done, std::int64_t total)> progress;
};

struct ConditionResult {
  std::string gap_label;
  std::string markers_label;
  std::int64_t gaps = 0;  // simulated gaps, over all files and repeats
  double mean_gap_frames = 0.0;
  double mean_gap_s = 0.0;
  std::vector<ErrorSummary> methods;  // in EvaluationReport::methods order
};

// One condition on one trial (the per-trial table).
struct TrialConditionResult {
  std::string trial;
  std::string gap_label;
  std::string markers_label;
  std::int64_t gaps = 0;
  std::vector<ErrorSummary> methods;  // in EvaluationReport::methods order
};

// One simulated gap: each method's mean error over its filled samples (NaN when it filled none)
// and how many it filled.
struct GapResult {
  std::string trial;
  std::string gap_label;
  std::string markers_label;
  long repeat = 0;
  Eigen::Index start_frame = 0;
  Eigen::Index length_frames = 0;
  std::vector<Eigen::Index> markers;
  std::vector<double> mean_mm;               // in EvaluationReport::methods order
  std::vector<std::int64_t> filled_samples;  // in EvaluationReport::methods order
};

struct MethodTiming {
  std::int64_t fills = 0;   // punched trials filled
  double seconds = 0.0;     // total wall time of those fills
  std::int64_t frames = 0;  // total frames of those trials
};

struct TrialInfo {
  std::string name;
  Eigen::Index frames = 0;
  Eigen::Index markers = 0;
  double rate_hz = 0.0;
  std::int64_t punched_trials = 0;
};

struct EvaluationReport {
  std::vector<std::string> methods;
  std::vector<bool> method_has_sd;
  std::vector<ConditionResult> conditions;      // gap-major, then marker spec
  std::vector<TrialConditionResult> per_trial;  // trial-major, then as `conditions`
  std::vector<GapResult> per_gap;               // in the order they were simulated
  std::vector<MethodTiming> timing;             // per method
  std::vector<TrialInfo> trials;
  std::vector<std::string> notes;  // skipped files / conditions, assumptions
  long repeats = 0;
  std::uint64_t seed = 0;
};

// Runs the whole evaluation. Deterministic given the config (timings aside).
EvaluationReport run_evaluation(const std::vector<EvaluationTrial>& trials,
                                const EvaluationConfig& config);

// Report writers. `with_timing` = false leaves wall times out (reproducible output).
[[nodiscard]] std::string gaps_csv_report(const EvaluationReport& report);
std::string markdown_report(const EvaluationReport& report, bool with_timing);
std::string json_report(const EvaluationReport& report, bool with_timing);
// Writes the gnuplot data and script next to `png_path` and runs gnuplot. Returns a one-line
// problem, or std::nullopt on success.
Expected<void, Error> write_plot(const EvaluationReport& report, const std::string& png_path);

// A recording read for evaluation, in mm; `fallback_units` / `fallback_rate_hz` (0 = none) for
// files that state no unit / rate (`units_assumed` says when mm was assumed).
struct EvaluationInput {
  EvaluationTrial trial;
  bool units_assumed = false;
};
[[nodiscard]] Expected<EvaluationInput, Error> read_evaluation_trial(
    const std::string& path, const std::string& fallback_units, double fallback_rate_hz = 0.0);

}  // namespace markerfill::app
