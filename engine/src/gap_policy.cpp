#include "markerfill/engine/gap_policy.hpp"

#include <limits>
#include <vector>

namespace markerfill::engine {
namespace {

enum class Reason : std::uint8_t { trusted, edge, long_gap, empty_frame };

}  // namespace

GapPolicyCounts apply_gap_policy(const FrameMatrix& input, const GapPolicy& policy,
                                 FillResult& result, FillReport* report) {
  const Eigen::Index frames = input.rows();
  const Eigen::Index markers = input.cols() / 3;
  const auto index = [markers](Eigen::Index t, Eigen::Index k) {
    return static_cast<std::size_t>(t * markers + k);
  };
  std::vector<bool> empty_frame(static_cast<std::size_t>(frames), true);
  for (Eigen::Index t = 0; t < frames; ++t) {
    for (Eigen::Index k = 0; k < markers && empty_frame[static_cast<std::size_t>(t)]; ++k) {
      if (marker_observed(input, t, k)) empty_frame[static_cast<std::size_t>(t)] = false;
    }
  }
  std::vector<Reason> reasons(static_cast<std::size_t>(frames * markers), Reason::trusted);
  for (Eigen::Index k = 0; k < markers; ++k) {
    Eigen::Index t = 0;
    while (t < frames) {
      if (marker_observed(input, t, k)) {
        ++t;
        continue;
      }
      const Eigen::Index first = t;
      while (t < frames && !marker_observed(input, t, k)) ++t;
      const Eigen::Index length = t - first;
      const bool edge = first == 0 || t == frames;
      Reason reason = Reason::trusted;
      if (edge && policy.edges == EdgeGaps::leave) {
        reason = Reason::edge;
      } else if (policy.max_gap_frames && length > *policy.max_gap_frames) {
        reason = Reason::long_gap;
      }
      for (Eigen::Index g = first; g < t; ++g) {
        reasons[index(g, k)] = reason == Reason::trusted && empty_frame[static_cast<std::size_t>(g)]
                                   ? Reason::empty_frame
                                   : reason;
      }
    }
  }

  GapPolicyCounts counts;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const bool with_sd = result.sd.rows() == frames && result.sd.cols() == markers;
  const bool with_predictors = result.predictors.size() == reasons.size();
  for (Eigen::Index t = 0; t < frames; ++t) {
    for (Eigen::Index k = 0; k < markers; ++k) {
      const std::size_t i = index(t, k);
      if (reasons[i] == Reason::trusted) continue;
      // Already without a position (e.g. a marker never seen): nothing to take back.
      if (result.states[i] == SampleState::unfillable || result.states[i] == SampleState::missing) {
        continue;
      }
      counts.edge_gap_samples += reasons[i] == Reason::edge;
      counts.long_gap_samples += reasons[i] == Reason::long_gap;
      counts.empty_frame_samples += reasons[i] == Reason::empty_frame;
      result.states[i] = SampleState::missing;
      result.positions.block<1, 3>(t, 3 * k).setConstant(nan);
      if (with_sd) result.sd(t, k) = nan;
      if (with_predictors) result.predictors[i] = predictor_none;
    }
  }
  if (report != nullptr) {
    report->filled_samples = 0;
    report->unfillable_samples = 0;
    report->coasted_frames = 0;
    for (Eigen::Index t = 0; t < frames; ++t) {
      bool coasted = false;
      for (Eigen::Index k = 0; k < markers; ++k) {
        const SampleState state = result.states[index(t, k)];
        report->filled_samples += state == SampleState::filled || state == SampleState::coasted;
        report->unfillable_samples += state == SampleState::unfillable;
        coasted = coasted || state == SampleState::coasted;
      }
      report->coasted_frames += coasted;
    }
  }
  return counts;
}

}  // namespace markerfill::engine
