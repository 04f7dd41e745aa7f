#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "markerfill/engine/types.hpp"

namespace markerfill::app {

// What a gap filler returns for a punched trial, in mm.
struct MethodOutput {
  engine::FrameMatrix positions;  // frames × 3·markers; NaN = no estimate
  engine::FrameMatrix sd;         // frames × markers, per-axis 1σ in mm; empty without sd
};

// A gap-filling method under evaluation. `run` takes the punched trial in mm and its rate.
struct EvaluationMethod {
  std::string name;
  bool has_sd = false;  // reports a 1σ for filled samples
  std::function<MethodOutput(const engine::FrameMatrix& frames_mm, double rate_hz)> run;
};

// Every method name `--methods` accepts, in report order:
// linear, spline, msvd, cv-kalman, published, subspace (the single-predictor subspace fill with
// our refinements), relational, fused, ours (= `markerfill fill` defaults), stream-0,
// stream-0.1, stream-0.25, stream-0.5.
const std::vector<std::string>& evaluation_method_names();

// The method of that name, or std::nullopt for an unknown name.
std::optional<EvaluationMethod> make_evaluation_method(const std::string& name);

// The streaming lag in seconds of a stream-* method, std::nullopt for other names.
std::optional<double> streaming_lag_s(const std::string& name);

}  // namespace markerfill::app
