#include "fill_adapter.hpp"

#include "markerfill/app/trial_units.hpp"

namespace markerfill::python {

double millimetres_per_unit_or_throw(const std::string& units, const std::string& source) {
  const formats::Result<app::UnitScale> scale = app::unit_scale(units, source);
  if (!scale) throw Error(scale.error().message);
  return scale->mm_per_unit;
}

app::FillPlan fill_plan(std::optional<long> lag, std::optional<long> warmup,
                        std::optional<double> tol, std::optional<long> rank, double sigma_r,
                        const std::string& training, const std::string& process_noise,
                        bool model_estimate, bool no_refit, const std::string& method,
                        std::optional<double> max_gap_s, std::optional<std::string> edges) {
  app::FillRequest request;
  if (!method.empty()) request.method = method;
  request.lag_frames = lag;
  request.warmup_frames = warmup;
  request.tol = tol;
  request.rank = rank;
  request.sigma_r = sigma_r;
  request.training = training;
  request.process_noise = process_noise;
  request.model_estimate = model_estimate;
  request.no_refit = no_refit;
  request.max_gap_s = max_gap_s;
  request.edges = std::move(edges);
  Expected<app::FillPlan, markerfill::Error> plan = request.validate();
  if (!plan) throw Error(plan.error().message);
  return std::move(plan).value();
}

}  // namespace markerfill::python
