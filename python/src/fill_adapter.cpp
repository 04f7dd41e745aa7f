#include "fill_adapter.hpp"

#include <optional>

#include "markerfill/formats/trial.hpp"
#include "trial_units.hpp"

namespace markerfill::python {

double millimetres_per_unit_or_throw(const std::string& units, const std::string& source) {
  formats::Trial trial;
  trial.units = units;
  formats::Result<clients::UnitScale> scale = clients::unit_scale(trial, source);
  if (!scale) throw Error(scale.error().message);
  return scale->mm_per_unit;
}

clients::FillArgs make_fill_args(std::optional<long> lag, std::optional<long> warmup,
                                 std::optional<double> tol, std::optional<long> rank,
                                 double sigma_r, const std::string& training,
                                 const std::string& process_noise, bool model_estimate,
                                 bool no_refit, const std::string& method) {
  // The check CLI11 makes on `markerfill fill --method`.
  if (!method.empty() && method != "subspace" && method != "relational" && method != "exemplar" &&
      method != "fused") {
    throw Error("--method must be subspace, relational, exemplar or fused, not '" + method + "'");
  }
  clients::FillArgs args;
  if (!method.empty()) args.method = method;
  args.lag_frames = lag;
  args.warmup_frames = warmup;
  args.tol = tol;
  args.rank = rank;
  args.sigma_r = sigma_r;
  args.training = training;
  args.process_noise = process_noise;
  args.model_estimate = model_estimate;
  args.no_refit = no_refit;
  return args;
}

engine::ModelOptions checked_model_options(const clients::FillArgs& args) {
  // The checks CLI11 makes on the flags before run_fill_command sees them.
  if (args.lag_frames && *args.lag_frames < 0) throw Error("--lag must be >= 0");
  if (args.warmup_frames && *args.warmup_frames <= 0) throw Error("--warmup must be > 0");
  if (args.rank && *args.rank <= 0) throw Error("--rank must be > 0");
  if (args.rank && args.tol) throw Error("--tol excludes --rank");
  if (!(args.sigma_r > 0.0)) throw Error("--sigma-r must be > 0");
  if (args.training != "auto" && args.training != "complete" && args.training != "all") {
    throw Error("--training must be auto, complete or all, not '" + args.training + "'");
  }
  if (args.process_noise != "std" && args.process_noise != "var") {
    throw Error("--process-noise must be std or var, not '" + args.process_noise + "'");
  }
  engine::ModelOptions model;
  if (const auto problem = clients::model_options_from(args, model); !problem) {
    throw Error(problem.error().message);
  }
  return model;
}

FillOutput fill(const Eigen::Ref<const engine::FrameMatrix>& positions, double rate_hz,
                const std::string& units, const clients::FillArgs& args) {
  const engine::ModelOptions model = checked_model_options(args);
  const double mm_per_unit = millimetres_per_unit_or_throw(units, "positions");
  // As run_fill_command: scale to mm, fill, scale back.
  const engine::FrameMatrix frames_mm = positions * mm_per_unit;
  FillOutput out;
  out.result = clients::run_fill(frames_mm, rate_hz, args, model, out.report, false);
  out.result.positions /= mm_per_unit;
  out.result.sd /= mm_per_unit;
  return out;
}

engine::StreamingOptions streaming_options(double rate_hz, const clients::FillArgs& args) {
  const engine::ModelOptions model = checked_model_options(args);
  return engine::stream_settings(clients::stream_settings_from(args, rate_hz, model));
}

}  // namespace markerfill::python
