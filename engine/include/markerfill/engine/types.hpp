#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace markerfill::engine {

using Matrix = Eigen::MatrixXd;
using Vector = Eigen::VectorXd;

// Frames are rows. Columns are x0, y0, z0, x1, y1, z1, ... (3 per marker). NaN = missing.
using FrameMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// What the filler did with one marker sample. Numeric values are stable (written to files).
enum class SampleState : std::uint8_t {
  observed = 0,    // measured in the input; position passed through unchanged
  filled = 1,      // missing in the input, estimated from the subspace model
  coasted = 2,     // missing, and no marker at all was observed in the frame: model prediction
  unfillable = 3,  // the model has no information for this marker (never observed in training)
  missing = 4,     // missing and not estimated (streaming: no model yet)
};

const char* to_string(SampleState state);

// Which predictors contributed to a filled sample: a bit set, 0 for observed, unfillable and
// missing samples. Numeric values are stable (written to files and to the wire).
enum PredictorBits : std::uint8_t {
  predictor_none = 0,
  predictor_subspace = 1 << 0,    // the low-dimensional Kalman smoother / filter
  predictor_relational = 1 << 1,  // rigid motion of neighbouring markers
  predictor_spline = 1 << 2,      // cubic spline of the marker's own samples
  predictor_local = 1 << 3,       // streaming fallback: moved with the observed centroid
  predictor_exemplar = 1 << 4,    // nearest poses elsewhere in the trial (ExemplarPredictor)
};

// Names of the predictors in `bits` joined by '+' in bit order ("subspace", "relational",
// "spline", "local", "exemplar"; e.g. "subspace+relational"); "" for predictor_none.
std::string predictor_names(std::uint8_t bits);
// Inverse of predictor_names (any order, case-insensitive); std::nullopt for an unknown name.
std::optional<std::uint8_t> parse_predictor_names(std::string_view text);

// A filled trial: positions for every sample the filler could estimate, a state per marker
// sample, and a 1-sigma uncertainty for every filled / coasted sample (NaN elsewhere).
struct FillResult {
  FrameMatrix positions;            // frames × 3·markers; NaN only where state is unfillable
  std::vector<SampleState> states;  // frames × markers, frame-major
  FrameMatrix sd;                   // frames × markers, per-axis 1σ in the input's length unit
  // frames × markers, frame-major, PredictorBits; empty = not recorded (treated as subspace
  // for filled / coasted samples).
  std::vector<std::uint8_t> predictors;

  [[nodiscard]] std::ptrdiff_t frame_count() const { return positions.rows(); }
  [[nodiscard]] std::ptrdiff_t marker_count() const { return positions.cols() / 3; }
  [[nodiscard]] SampleState state(std::ptrdiff_t frame, std::ptrdiff_t marker) const {
    return states[static_cast<std::size_t>(frame * marker_count() + marker)];
  }
};

// True when all three coordinates of marker `marker` in row `frame` are finite.
inline bool marker_observed(const FrameMatrix& frames, std::ptrdiff_t frame,
                            std::ptrdiff_t marker) {
  return std::isfinite(frames(frame, 3 * marker)) && std::isfinite(frames(frame, 3 * marker + 1)) &&
         std::isfinite(frames(frame, 3 * marker + 2));
}

}  // namespace markerfill::engine
