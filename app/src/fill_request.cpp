#include "markerfill/app/fill_request.hpp"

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

}  // namespace markerfill::app
