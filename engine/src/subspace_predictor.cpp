#include "markerfill/engine/subspace_predictor.hpp"

namespace markerfill::engine {

SubspacePredictor::SubspacePredictor(const FrameMatrix& frames,
                                     std::shared_ptr<const SubspaceModel> model,
                                     const Vector& model_error, const RefineOptions& refinement,
                                     const OutputOptions& output, bool refine) {
  if (!refine) {
    result_ = fill_with_model(frames, std::move(model), output, &report_);
  } else {
    FrameMatrix estimate;
    result_ = fill_with_model(frames, std::move(model), output, &report_, &estimate);
    refine_gaps(frames, estimate, model_error, result_.states, refinement, result_.positions,
                &result_.sd);
  }
}

std::optional<GapPrediction> SubspacePredictor::predict(const Gap& gap) const {
  const Eigen::Index N = result_.marker_count();
  if (gap.length_frames <= 0 || gap.start_frame < 0 || gap.end_frame() > result_.frame_count()) {
    return std::nullopt;
  }
  GapPrediction out;
  out.positions.resize(gap.length_frames, 3);
  out.variance.resize(gap.length_frames);
  for (Eigen::Index i = 0; i < gap.length_frames; ++i) {
    const Eigen::Index u = gap.start_frame + i;
    const SampleState s = result_.states[static_cast<std::size_t>(u * N + gap.marker)];
    if (s != SampleState::filled && s != SampleState::coasted) return std::nullopt;
    out.positions.row(i) = result_.positions.row(u).segment<3>(3 * gap.marker);
    const double sd = result_.sd(u, gap.marker);
    out.variance(i) = sd * sd;
  }
  return out;
}

}  // namespace markerfill::engine
