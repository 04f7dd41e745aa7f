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

}  // namespace markerfill::engine
