#include "markerfill/app/evaluation_methods.hpp"

#include "markerfill/app/fill.hpp"
#include "markerfill/app/fill_methods.hpp"
#include "markerfill/engine/baselines/cv_kalman.hpp"
#include "markerfill/engine/baselines/linear.hpp"
#include "markerfill/engine/baselines/msvd.hpp"
#include "markerfill/engine/cubic_spline.hpp"
#include "markerfill/engine/offline_filler.hpp"
#include "markerfill/engine/streaming_fill.hpp"

namespace markerfill::app {

namespace {

struct StreamingMethod {
  const char* name;
  double lag_s;
};
constexpr StreamingMethod streaming_methods[] = {
    {"stream-0", 0.0}, {"stream-0.1", 0.1}, {"stream-0.25", 0.25}, {"stream-0.5", 0.5}};

MethodOutput from_fill(engine::FillResult result) {
  return MethodOutput{std::move(result.positions), std::move(result.sd)};
}

}  // namespace

const std::vector<std::string>& evaluation_method_names() {
  static const std::vector<std::string> names = {
      "linear",   "spline", "msvd", "cv-kalman", "published",  "subspace",    "relational",
      "exemplar", "fused",  "ours", "stream-0",  "stream-0.1", "stream-0.25", "stream-0.5"};
  return names;
}

std::optional<double> streaming_lag_s(const std::string& name) {
  for (const StreamingMethod& m : streaming_methods) {
    if (name == m.name) return m.lag_s;
  }
  return std::nullopt;
}

std::optional<EvaluationMethod> make_evaluation_method(const std::string& name) {
  EvaluationMethod method;
  method.name = name;
  if (name == "linear") {
    method.run = [](const engine::FrameMatrix& frames, double) {
      return MethodOutput{engine::baselines::fill_linear(frames), {}};
    };
  } else if (name == "spline") {
    method.run = [](const engine::FrameMatrix& frames, double) {
      return MethodOutput{engine::fill_cubic_spline(frames), {}};
    };
  } else if (name == "msvd") {
    method.run = [](const engine::FrameMatrix& frames, double) {
      return MethodOutput{engine::baselines::fill_msvd(frames), {}};
    };
  } else if (name == "cv-kalman") {
    method.has_sd = true;
    method.run = [](const engine::FrameMatrix& frames, double rate_hz) {
      engine::baselines::CvKalmanResult result = engine::baselines::fill_cv_kalman(frames, rate_hz);
      return MethodOutput{std::move(result.positions), std::move(result.sd)};
    };
  } else if (name == "published") {
    method.has_sd = true;
    method.run = [](const engine::FrameMatrix& frames, double) {
      // Burke & Lasenby 2016 as published: PCA from complete frames, Q from the std of frame
      // differences, rank rule tol 0.0025, R = 1e-3·I mm².
      return from_fill(engine::fill_offline(frames, engine::FillOptions::published()));
    };
  } else if (name == "subspace") {
    method.has_sd = true;
    method.run = [](const engine::FrameMatrix& frames, double) {
      engine::FillOptions options = engine::FillOptions::subspace();
      options.run_tasks = thread_task_runner();
      return from_fill(engine::fill_offline(frames, options));
    };
  } else if (const std::optional<engine::FillMethod> fill_method = fill_method_from_name(name)) {
    // relational, exemplar, fused: the engine's fill with that method and default settings.
    method.has_sd = true;
    method.run = [fill_method = *fill_method](const engine::FrameMatrix& frames, double) {
      engine::FillOptions options;
      options.method = fill_method;
      options.run_tasks = thread_task_runner();
      return from_fill(engine::fill_offline(frames, options));
    };
  } else if (name == "ours") {
    // Exactly `markerfill fill` with default settings (offline).
    method.has_sd = true;
    method.run = [](const engine::FrameMatrix& frames, double rate_hz) {
      static const FillPlan plan = FillRequest{}.validate().value();  // the defaults are valid
      engine::FillReport report;
      // The default plan has no gap cap, so the fill cannot fail for want of a rate.
      return from_fill(fill_frames(frames, rate_hz, plan, report).value());
    };
  } else if (const std::optional<double> lag_s = streaming_lag_s(name)) {
    method.has_sd = true;
    const double lag = *lag_s;
    method.run = [lag](const engine::FrameMatrix& frames, double rate_hz) {
      engine::StreamSettings settings;  // markerfilld's defaults at this lag
      settings.rate_hz = rate_hz;
      settings.lag_s = lag;
      return from_fill(engine::fill_streaming(frames, engine::stream_settings(settings)));
    };
  } else {
    return std::nullopt;
  }
  return method;
}

}  // namespace markerfill::app
