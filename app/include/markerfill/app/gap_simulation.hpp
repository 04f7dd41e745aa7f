#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "markerfill/engine/types.hpp"

namespace markerfill::app {

// Deterministic, platform-independent random numbers for gap simulation (splitmix64; the
// standard distributions are implementation-defined, so they are not used).
class GapRng {
 public:
  explicit GapRng(std::uint64_t seed) : state_(seed) {}
  std::uint64_t next();
  // Uniform in [0, n); n > 0. Rejection sampling, so no modulo bias.
  std::uint64_t below(std::uint64_t n);

 private:
  std::uint64_t state_;
};

// A seed for one (file, repeat) pair derived from the run seed, so that a file's gaps do not
// depend on which other files are evaluated with it.
std::uint64_t derive_seed(std::uint64_t seed, std::uint64_t file_index, std::uint64_t repeat);

// One simulated gap: `markers` hidden over frames [start_frame, start_frame + length_frames).
// Each listed marker is observed in the original trial on every frame of the gap and on the
// frames just before and just after it, so the gap is interior and exactly this long.
struct SimulatedGap {
  std::size_t condition = 0;  // index of the condition this gap belongs to
  Eigen::Index start_frame = 0;
  Eigen::Index length_frames = 0;
  std::vector<Eigen::Index> markers;  // scored markers, ascending
  bool blackout = false;              // every marker was hidden over the interval
};

// What to simulate: hide `marker_count` markers (0 = blackout: every marker) for
// `length_frames` frames.
struct GapRequest {
  Eigen::Index length_frames = 0;
  Eigen::Index marker_count = 0;  // 0 = blackout
};

// Per-marker table of where a clean interior gap of a given length can start.
class GapPlanner {
 public:
  // `earliest_start`: gaps start no earlier than this frame (e.g. after a streaming warm-up).
  GapPlanner(const engine::FrameMatrix& frames, Eigen::Index earliest_start);

  // Draws a gap for `request` whose interval, widened by `margin_frames` on each side, does not
  // meet any interval in `taken` (pairs of [first, last] frames). std::nullopt when there is
  // no such interval. For k markers: a start is drawn uniformly among the starts where at
  // least k markers can be hidden, then k of those markers uniformly. For a blackout: uniformly
  // among starts where at least one marker is observed around the whole gap; those markers are
  // scored, all markers are hidden.
  std::optional<SimulatedGap> draw(const GapRequest& request, Eigen::Index margin_frames,
                                   const std::vector<std::pair<Eigen::Index, Eigen::Index>>& taken,
                                   GapRng& rng) const;

  // Whether any start at all exists for the request (ignoring other gaps).
  [[nodiscard]] bool feasible(const GapRequest& request) const;

 private:
  // Markers that are observed on every frame of [start - 1, start + length].
  [[nodiscard]] std::vector<Eigen::Index> clean_markers(Eigen::Index start,
                                                        Eigen::Index length) const;
  [[nodiscard]] std::vector<Eigen::Index> candidate_starts(
      const GapRequest& request, Eigen::Index margin_frames,
      const std::vector<std::pair<Eigen::Index, Eigen::Index>>& taken) const;

  Eigen::Index frame_count_;
  Eigen::Index marker_count_;
  Eigen::Index earliest_start_;
  // observed_prefix_[m][t] = number of observed samples of marker m in frames [0, t).
  std::vector<std::vector<std::int32_t>> observed_prefix_;
};

// A trial copy with its gaps punched in (hidden samples set to NaN).
struct PunchedTrial {
  engine::FrameMatrix frames;
  std::vector<SimulatedGap> gaps;  // non-overlapping in time
};

// Hides the gap's samples in `frames` (all markers over the interval for a blackout).
void punch_gap(engine::FrameMatrix& frames, const SimulatedGap& gap);

// For one repeat: places one gap for each request, packing several into one trial copy when
// their intervals (widened by margin_frames) do not overlap, at most max_gaps_per_trial per
// copy (0 = no limit). Requests with no feasible interval are left out. The result depends
// only on the inputs and the rng state.
std::vector<PunchedTrial> simulate_repeat(const engine::FrameMatrix& frames,
                                          const GapPlanner& planner,
                                          const std::vector<GapRequest>& requests,
                                          Eigen::Index margin_frames,
                                          std::size_t max_gaps_per_trial, GapRng& rng);

}  // namespace markerfill::app
