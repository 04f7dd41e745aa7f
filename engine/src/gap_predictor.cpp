#include "markerfill/engine/gap_predictor.hpp"

namespace markerfill::engine {

std::vector<Gap> find_gaps(const FrameMatrix& frames) {
  const Eigen::Index T = frames.rows();
  const Eigen::Index N = frames.cols() / 3;
  std::vector<Gap> gaps;
  for (Eigen::Index k = 0; k < N; ++k) {
    bool seen = false;
    for (Eigen::Index t = 0; t < T && !seen; ++t) seen = marker_observed(frames, t, k);
    if (!seen) continue;
    Eigen::Index t = 0;
    while (t < T) {
      if (marker_observed(frames, t, k)) {
        ++t;
        continue;
      }
      const Eigen::Index start = t;
      while (t < T && !marker_observed(frames, t, k)) ++t;
      gaps.push_back(Gap{k, start, t - start});
    }
  }
  return gaps;
}

std::optional<GapPrediction> prediction_from_fill(const FillResult& fill, Eigen::Index first_frame,
                                                  const Gap& gap) {
  if (gap.length_frames <= 0 || gap.start_frame < first_frame ||
      gap.end_frame() > first_frame + fill.frame_count()) {
    return std::nullopt;
  }
  const Eigen::Index N = fill.marker_count();
  GapPrediction out;
  out.positions.resize(gap.length_frames, 3);
  out.variance.resize(gap.length_frames);
  for (Eigen::Index i = 0; i < gap.length_frames; ++i) {
    const Eigen::Index u = gap.start_frame + i - first_frame;
    const SampleState s = fill.states[static_cast<std::size_t>(u * N + gap.marker)];
    if (s != SampleState::filled && s != SampleState::coasted) return std::nullopt;
    out.positions.row(i) = fill.positions.row(u).segment<3>(3 * gap.marker);
    const double sd = fill.sd(u, gap.marker);
    out.variance(i) = sd * sd;
  }
  return out;
}

}  // namespace markerfill::engine
