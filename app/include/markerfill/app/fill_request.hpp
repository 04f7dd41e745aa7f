#pragma once

#include <optional>
#include <string>
#include <vector>

#include "markerfill/app/fill_limits.hpp"
#include "markerfill/app/fill_methods.hpp"
#include "markerfill/common/expected.hpp"
#include "markerfill/engine/gap_policy.hpp"
#include "markerfill/engine/offline_filler.hpp"
#include "markerfill/engine/streaming_fill.hpp"

namespace markerfill::app {

struct FillPlan;

// What to fill and how: the settings of `markerfill fill` and Python `markerfill.fill`, named
// as the command line's flags. Front ends fill it from their arguments and call validate().
struct FillRequest {
  std::string method = default_fill_method;  // offline: a fill_method_names() entry
  std::optional<long> lag_frames;            // set: the streaming computation
  std::optional<long> warmup_frames;         // default: 2 s of frames (240 when rate unknown)
  std::optional<double> tol;
  std::optional<long> rank;
  double sigma_r = 1e-3;              // mm²
  std::string training = "auto";      // auto | complete | all
  std::string process_noise = "std";  // std | var
  bool model_estimate = false;        // output the model estimate for observed samples too
  bool no_refit = false;              // with lag: keep the warm-up model (markerfilld --no-refit)
  std::string model_schedule;         // with lag: replay this schedule (record --schedule-out)
  double max_memory_gib = default_fill_max_memory_gib;  // input size cap; 0 = none
  // Gap policy of the offline fill (engine/gap_policy.hpp): gaps longer than this stay missing
  // (unset: no cap), and gaps touching the trial's start or end are filled or left ("fill" |
  // "leave", unset: leave). The streaming computation (lag) fills as markerfilld does: either
  // set with a lag is refused.
  std::optional<double> max_gap_s;
  std::optional<std::string> edges;

  // The checks on every setting, in one place, and the schedule file read once. The error is
  // one line naming the flag (a usage error: the CLI exits 2).
  [[nodiscard]] Expected<FillPlan, Error> validate() const;
};

// A validated request: the engine options it stands for.
struct FillPlan {
  FillRequest request;
  engine::ModelOptions model;
  engine::FillMethod method = engine::FillMethod::fused;
  std::vector<engine::ModelSpan> schedule;  // the model schedule file's spans (with lag)
  bool gap_policy_applies = true;           // offline: yes; the streaming computation: no
  engine::EdgeGaps edges = engine::EdgeGaps::leave;
  bool parallel = true;  // offline: the fill's independent parts on threads (else the caller's)

  // The policy for a trial of this rate; fails when a gap cap is set and the rate is unknown.
  [[nodiscard]] Expected<engine::GapPolicy, Error> gap_policy(double rate_hz) const;
  // "edges leave, max gap none" / "edges fill, max gap 0.5 s": the choices, for summaries.
  [[nodiscard]] std::string gap_policy_text() const;
};

}  // namespace markerfill::app
