#include "markerfill/app/fill_request.hpp"

#include <cmath>
#include <cstdio>

#include "markerfill/app/model_schedule.hpp"

namespace markerfill::app {

Expected<FillPlan, Error> FillRequest::validate() const {
  FillPlan plan;
  const std::optional<engine::FillMethod> fill_method = fill_method_from_name(method);
  if (!fill_method) {
    return Error{"--method must be " + fill_method_choices() + ", not '" + method + "'"};
  }
  plan.method = *fill_method;
  if (lag_frames && *lag_frames < 0) return Error{"--lag must be >= 0"};
  if (warmup_frames && *warmup_frames <= 0) return Error{"--warmup must be > 0"};
  if (rank && *rank <= 0) return Error{"--rank must be > 0"};
  if (rank && tol) return Error{"--tol excludes --rank"};
  if (!(sigma_r > 0.0)) return Error{"--sigma-r must be > 0"};
  if (training != "auto" && training != "complete" && training != "all") {
    return Error{"--training must be auto, complete or all, not '" + training + "'"};
  }
  if (process_noise != "std" && process_noise != "var") {
    return Error{"--process-noise must be std or var, not '" + process_noise + "'"};
  }
  if (tol) {
    if (!(*tol > 0.0 && *tol < 1.0)) return Error{"--tol must be in (0, 1)"};
    plan.model.tol = *tol;
  }
  if (!(max_memory_gib >= 0.0)) return Error{"--max-memory-gib must be >= 0"};
  if (rank) plan.model.rank = *rank;
  plan.model.sigma_r = sigma_r;
  if (training == "complete") plan.model.training = engine::TrainingFrames::complete_only;
  if (training == "all") plan.model.training = engine::TrainingFrames::all_frames;
  if (process_noise == "var") plan.model.process_noise = engine::ProcessNoise::diff_variance;
  if (max_gap_s && !(*max_gap_s > 0.0 && *max_gap_s < 1e9)) {
    return Error{"--max-gap must be a number of seconds > 0"};
  }
  if (edges) {
    if (*edges == "fill") {
      plan.edges = engine::EdgeGaps::fill;
    } else if (*edges != "leave") {
      return Error{"--edges must be fill or leave, not '" + *edges + "'"};
    }
  }
  if (lag_frames && (max_gap_s || edges)) {
    return Error{std::string(max_gap_s ? "--max-gap" : "--edges") +
                 " applies to the offline fill; with --lag every gap is filled as markerfilld "
                 "fills it"};
  }
  plan.gap_policy_applies = !lag_frames;
  if (!model_schedule.empty()) {
    if (!lag_frames) return Error{"--model-schedule needs --lag"};
    std::optional<std::vector<engine::ModelSpan>> spans = read_model_schedule(model_schedule);
    if (!spans) {
      return Error{model_schedule + " is not a model schedule (record --schedule-out)"};
    }
    plan.schedule = std::move(*spans);
  }
  plan.request = *this;
  return plan;
}

Expected<engine::GapPolicy, Error> FillPlan::gap_policy(double rate_hz) const {
  engine::GapPolicy policy;
  policy.edges = edges;
  if (request.max_gap_s) {
    if (!(rate_hz > 0.0)) {
      return Error{"--max-gap is in seconds and the frame rate is unknown"};
    }
    // A gap of n frames lasts n frame periods; the small slack keeps 0.5 s at 100 Hz = 50.
    policy.max_gap_frames =
        static_cast<std::int64_t>(std::floor(*request.max_gap_s * rate_hz + 1e-9));
  }
  return policy;
}

std::string FillPlan::gap_policy_text() const {
  if (!gap_policy_applies) return "every gap filled";
  char cap[64] = "none";
  if (request.max_gap_s) std::snprintf(cap, sizeof cap, "%g s", *request.max_gap_s);
  return std::string("edges ") + (edges == engine::EdgeGaps::fill ? "fill" : "leave") +
         ", max gap " + cap;
}

}  // namespace markerfill::app
