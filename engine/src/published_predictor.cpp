#include "markerfill/engine/published_predictor.hpp"

namespace markerfill::engine {

PublishedPredictor::PublishedPredictor(const FrameMatrix& frames, const OutputOptions& output)
    : frames_(frames), output_(output) {}

bool PublishedPredictor::ran() const {
  return ran_.load();
}

std::optional<GapPrediction> PublishedPredictor::predict(const Gap& gap) const {
  std::call_once(once_, [&]() {
    FillOptions options = FillOptions::published();
    options.output = output_;
    result_ = fill_offline(frames_, options);
    ran_.store(true);
  });
  const FillResult& r = *result_;
  if (gap.length_frames <= 0 || gap.start_frame < 0 || gap.end_frame() > r.frame_count()) {
    return std::nullopt;
  }
  const Eigen::Index N = r.marker_count();
  GapPrediction out;
  out.positions.resize(gap.length_frames, 3);
  out.variance.resize(gap.length_frames);
  for (Eigen::Index i = 0; i < gap.length_frames; ++i) {
    const Eigen::Index u = gap.start_frame + i;
    const SampleState s = r.states[static_cast<std::size_t>(u * N + gap.marker)];
    if (s != SampleState::filled && s != SampleState::coasted) return std::nullopt;
    out.positions.row(i) = r.positions.row(u).segment<3>(3 * gap.marker);
    const double sd = r.sd(u, gap.marker);
    out.variance(i) = sd * sd;
  }
  return out;
}

}  // namespace markerfill::engine
