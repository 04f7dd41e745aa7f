#pragma once

#include <map>
#include <memory>
#include <mutex>
#include <vector>

#include "markerfill/engine/gap_predictor.hpp"
#include "markerfill/engine/rigid_transform.hpp"

namespace markerfill::engine {

struct ExemplarOptions {
  // K: the markers whose rigid motion defines the body-local frame around the gap's marker.
  int frame_markers = 4;
  // M: the markers whose local positions describe "the pose of the body near the marker".
  int describing_markers = 10;
  // k: library frames nearest to each gap frame's description that the estimate is built from.
  int nearest_frames = 60;
  // In a short trial k is at most half the library; below this the predictor does not serve.
  int min_nearest_frames = 8;
  // true: a kernel-weighted ridge regression on the neighbours' descriptions (first order, its
  // intercept is the estimate); false: their inverse-squared-distance mean (zero order).
  bool local_regression = true;
  // λ of the ridge on the slope coefficients (descriptions are standardised, so unit-free).
  double ridge = 1.0;
  // Library frames lie at least this far from the gap (a frame next to the gap is nearly the
  // gap's own first frame and would stand in for it).
  Eigen::Index exclusion_frames = 5;
  // A neighbour ranks by the spread of its distance to the marker over frames where both are
  // seen; it needs this many of them.
  Eigen::Index min_common_frames = 30;
  // The library is every `stride`-th frame, stride = ceil(frames / max_library_frames): the
  // cost per gap frame stays bounded on long trials, which hold many similar cycles.
  Eigen::Index max_library_frames = 1200;
  // The estimate is computed at every query_stride-th gap frame (and both ends) and
  // interpolated linearly in the local frame between them: the local position varies slowly,
  // the rigid motion of the frame markers is applied at every frame.
  Eigen::Index query_stride = 3;
};

// Nearest-pose (exemplar) gap predictor. For a gap of marker j:
//  1. j's neighbours that are observed through the whole gap, ranked by the standard deviation
//     of their distance to j (most rigid first); the first K define a local frame per frame (the
//     rigid motion, fit_rigid, of their shape at the gap's first frame onto their positions);
//  2. every frame is described by the local positions of j's first M neighbours, standardised
//     over the library (the frames where j and they are observed, away from the gap);
//  3. at a gap frame, j's local position is estimated from the k library frames nearest to it by
//     that description (local_regression: a biweight-kernel ridge regression on the centred
//     descriptions whose intercept is the estimate; else their inverse-squared-distance mean),
//     mapped back to global by that frame's rigid motion;
//  4. the same estimate at the observed frames next to the gap (a − 1 and b) gives the offsets
//     at both ends, blended away linearly over the gap (one side's at the trial's edge).
// For cyclic motion the nearest descriptions are the same phase of other cycles; in general the
// same nearby joint angles: the non-linear relation one global subspace cannot hold. Serves
// every gap (edges too) that has at least 3 frame markers observed through it and enough library
// frames. The variance is the kernel-weighted spread of the neighbours about the estimate.
// Thread-safe: predict may be called concurrently (the per-marker rankings and the local frames
// of each frame-marker set are computed once, under a lock).
class ExemplarPredictor final : public GapPredictor {
 public:
  explicit ExemplarPredictor(const FrameMatrix& frames, ExemplarOptions options = {});

  [[nodiscard]] PredictorBits bit() const override { return predictor_exemplar; }
  [[nodiscard]] std::optional<GapPrediction> predict(const Gap& gap) const override;

 private:
  // Rigid motions (local → global) of one frame-marker set at the library frames.
  struct LocalFrames {
    Eigen::Matrix3Xd shape;              // the set's positions at its first grid frame
    std::vector<RigidTransform> motion;  // per library-grid frame (t = i·stride): shape → frame
    std::vector<std::uint8_t> valid;     // the whole set was observed there
  };
  // Per marker: the standard deviation of its distance to every other marker (NaN: too few
  // common frames), over the library grid.
  const std::vector<double>& distance_spread(Eigen::Index marker) const;
  // `frame_set` ascending. nullptr when the set is never observed whole on the grid.
  std::shared_ptr<const LocalFrames> local_frames(const std::vector<Eigen::Index>& frame_set) const;

  const FrameMatrix& frames_;
  ExemplarOptions options_;
  Eigen::Index stride_ = 1;
  mutable std::mutex mutex_;
  mutable std::map<Eigen::Index, std::vector<double>> spread_;
  mutable std::map<std::vector<Eigen::Index>, std::shared_ptr<const LocalFrames>> local_;
};

}  // namespace markerfill::engine
