#include "markerfill/engine/offline_filler.hpp"

#include <cmath>

#include "markerfill/engine/kalman_filter.hpp"
#include "markerfill/engine/rts_smoother.hpp"

namespace markerfill::engine {

FillResult pass_through(const FrameMatrix& frames) {
  const Eigen::Index T = frames.rows();
  const Eigen::Index N = frames.cols() / 3;
  FillResult result;
  result.positions = frames;
  result.states.assign(static_cast<std::size_t>(T * N), SampleState::observed);
  result.sd = FrameMatrix::Constant(T, N, std::nan(""));
  for (Eigen::Index t = 0; t < T; ++t) {
    for (Eigen::Index k = 0; k < N; ++k) {
      if (!marker_observed(frames, t, k)) {
        result.positions.row(t).segment(3 * k, 3).setConstant(std::nan(""));
        result.states[static_cast<std::size_t>(t * N + k)] = SampleState::unfillable;
      }
    }
  }
  return result;
}

FillOptions FillOptions::published() {
  FillOptions o;
  o.model.training = TrainingFrames::complete_only;
  o.model.process_noise = ProcessNoise::diff_std;
  o.model.tol = 0.0025;
  o.model.sigma_r = 1e-3;
  o.refine = false;
  o.tolerance_candidates.clear();
  return o;
}

FillResult fill_with_model(const FrameMatrix& frames, std::shared_ptr<const SubspaceModel> model,
                           const OutputOptions& options, FillReport* report,
                           FrameMatrix* model_estimate) {
  const Eigen::Index T = frames.rows();
  const Eigen::Index N = frames.cols() / 3;
  SubspaceKalmanFilter filter(model);
  std::vector<FilterStep> steps;
  steps.reserve(static_cast<std::size_t>(T));
  std::vector<std::vector<std::uint8_t>> masks(static_cast<std::size_t>(T));
  std::vector<std::vector<std::uint8_t>> needs(static_cast<std::size_t>(T));
  std::vector<Matrix> directions(static_cast<std::size_t>(T));
  for (Eigen::Index t = 0; t < T; ++t) {
    const std::size_t ts = static_cast<std::size_t>(t);
    const Vector y = frames.row(t).transpose();
    masks[ts] = observation_mask(*model, y);
    steps.push_back(filter.step(y, masks[ts]));
    needs[ts] = markers_to_estimate(*model, masks[ts], options);
    bool any = false;
    for (std::uint8_t n : needs[ts]) any = any || n != 0;
    if (any) directions[ts] = estimate_directions(*model, needs[ts]);
  }
  const SmoothedTrial smoothed = rts_smooth(steps, directions);
  if (model_estimate != nullptr) {
    model_estimate->resize(T, 3 * N);
    for (Eigen::Index t = 0; t < T; ++t) {
      model_estimate->row(t) = (model->mean + model->basis * smoothed.x[static_cast<std::size_t>(t)]).transpose();
    }
  }

  FillResult result;
  result.positions.resize(T, 3 * N);
  result.states.resize(static_cast<std::size_t>(T * N));
  result.sd.resize(T, N);
  FillReport local;
  for (Eigen::Index t = 0; t < T; ++t) {
    const std::size_t ts = static_cast<std::size_t>(t);
    const Vector& variance = smoothed.variance[ts];
    Vector positions(3 * N);
    Vector sd(N);
    write_estimate(*model, frames.row(t).transpose(), masks[ts], needs[ts], smoothed.x[ts],
                   variance, steps[ts].coasted, options, positions, &result.states[ts * static_cast<std::size_t>(N)], sd);
    result.positions.row(t) = positions.transpose();
    result.sd.row(t) = sd.transpose();
    local.coasted_frames += steps[ts].coasted;
  }
  for (SampleState s : result.states) {
    local.filled_samples += s == SampleState::filled || s == SampleState::coasted;
    local.unfillable_samples += s == SampleState::unfillable;
  }
  local.model = std::move(model);
  local.steady_state_steps = filter.steady_state_steps();
  if (report != nullptr) *report = std::move(local);
  return result;
}

FillResult fill_offline(const FrameMatrix& frames, const FillOptions& options, FillReport* report) {
  ModelOptions model_options = options.model;
  // Validation blocks of ~1/20 of the trial (at least 10 frames) keep train and test apart in time.
  const Eigen::Index block = std::max<Eigen::Index>(10, frames.rows() / 20);
  if (!options.tolerance_candidates.empty() && !model_options.rank) {
    model_options.tol = select_tolerance(frames, model_options, options.tolerance_candidates, block);
  }
  std::optional<SubspaceModel> model = fit_subspace(frames, model_options);
  if (!model) {
    FillResult result = pass_through(frames);
    if (report != nullptr) {
      *report = FillReport{};
      for (SampleState s : result.states) report->unfillable_samples += s == SampleState::unfillable;
    }
    return result;
  }
  std::shared_ptr<const SubspaceModel> shared = std::make_shared<const SubspaceModel>(std::move(*model));
  if (!options.refine) {
    FillResult result = fill_with_model(frames, shared, options.output, report);
    if (report != nullptr) report->tolerance = model_options.tol;
    return result;
  }
  FrameMatrix estimate;
  FillResult result = fill_with_model(frames, shared, options.output, report, &estimate);
  const Vector model_error = held_out_marker_error(frames, model_options, block);
  refine_gaps(frames, estimate, model_error, result.states, options.refinement, result.positions,
              &result.sd);
  if (report != nullptr) report->tolerance = model_options.tol;
  return result;
}

}  // namespace markerfill::engine
