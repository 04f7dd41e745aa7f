#include "markerfill/app/gap_simulation.hpp"

#include <algorithm>
#include <limits>

namespace markerfill::app {

std::uint64_t GapRng::next() {
  // splitmix64 (Steele, Lea & Flood 2014).
  state_ += 0x9e3779b97f4a7c15ULL;
  std::uint64_t z = state_;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

std::uint64_t GapRng::below(std::uint64_t n) {
  const std::uint64_t limit =
      std::numeric_limits<std::uint64_t>::max() - std::numeric_limits<std::uint64_t>::max() % n;
  std::uint64_t value = next();
  while (value >= limit) value = next();
  return value % n;
}

std::uint64_t derive_seed(std::uint64_t seed, std::uint64_t file_index, std::uint64_t repeat) {
  GapRng mix(seed ^ (0x632be59bd9b4e019ULL * (file_index + 1)));
  const std::uint64_t a = mix.next();
  GapRng mix2(a ^ (0x8cb92ba72f3d8dd7ULL * (repeat + 1)));
  return mix2.next();
}

GapPlanner::GapPlanner(const engine::FrameMatrix& frames, Eigen::Index earliest_start)
    : frame_count_(frames.rows()),
      marker_count_(frames.cols() / 3),
      earliest_start_(std::max<Eigen::Index>(1, earliest_start)) {
  observed_prefix_.resize(static_cast<std::size_t>(marker_count_));
  for (Eigen::Index m = 0; m < marker_count_; ++m) {
    std::vector<std::int32_t>& prefix = observed_prefix_[static_cast<std::size_t>(m)];
    prefix.assign(static_cast<std::size_t>(frame_count_ + 1), 0);
    for (Eigen::Index t = 0; t < frame_count_; ++t) {
      prefix[static_cast<std::size_t>(t + 1)] =
          prefix[static_cast<std::size_t>(t)] + (engine::marker_observed(frames, t, m) ? 1 : 0);
    }
  }
}

std::vector<Eigen::Index> GapPlanner::clean_markers(Eigen::Index start, Eigen::Index length) const {
  std::vector<Eigen::Index> markers;
  const auto first = static_cast<std::size_t>(start - 1);
  const auto end = static_cast<std::size_t>(start + length + 1);
  const auto needed = static_cast<std::int32_t>(length + 2);
  for (Eigen::Index m = 0; m < marker_count_; ++m) {
    const std::vector<std::int32_t>& prefix = observed_prefix_[static_cast<std::size_t>(m)];
    if (prefix[end] - prefix[first] == needed) markers.push_back(m);
  }
  return markers;
}

std::vector<Eigen::Index> GapPlanner::candidate_starts(
    const GapRequest& request, Eigen::Index margin_frames,
    const std::vector<std::pair<Eigen::Index, Eigen::Index>>& taken) const {
  std::vector<Eigen::Index> starts;
  const Eigen::Index length = request.length_frames;
  if (length <= 0 || request.marker_count < 0 || request.marker_count > marker_count_) {
    return starts;
  }
  const Eigen::Index needed = std::max<Eigen::Index>(1, request.marker_count);
  // Interior: frame start - 1 and frame start + length exist.
  for (Eigen::Index s = earliest_start_; s + length <= frame_count_ - 1; ++s) {
    const Eigen::Index lo = s - margin_frames;
    const Eigen::Index hi = s + length - 1 + margin_frames;
    const bool overlaps = std::any_of(taken.begin(), taken.end(), [&](const auto& interval) {
      return !(hi < interval.first || lo > interval.second);
    });
    if (overlaps) continue;
    if (static_cast<Eigen::Index>(clean_markers(s, length).size()) >= needed) starts.push_back(s);
  }
  return starts;
}

bool GapPlanner::feasible(const GapRequest& request) const {
  return !candidate_starts(request, 0, {}).empty();
}

std::optional<SimulatedGap> GapPlanner::draw(
    const GapRequest& request, Eigen::Index margin_frames,
    const std::vector<std::pair<Eigen::Index, Eigen::Index>>& taken, GapRng& rng) const {
  const std::vector<Eigen::Index> starts = candidate_starts(request, margin_frames, taken);
  if (starts.empty()) return std::nullopt;
  SimulatedGap gap;
  gap.start_frame = starts[static_cast<std::size_t>(rng.below(starts.size()))];
  gap.length_frames = request.length_frames;
  gap.blackout = request.marker_count == 0;
  std::vector<Eigen::Index> eligible = clean_markers(gap.start_frame, gap.length_frames);
  if (gap.blackout) {
    gap.markers = std::move(eligible);
    return gap;
  }
  // Partial Fisher–Yates: the first k entries become a uniform random k-subset.
  const auto k = static_cast<std::size_t>(request.marker_count);
  for (std::size_t i = 0; i < k; ++i) {
    const std::size_t j = i + static_cast<std::size_t>(rng.below(eligible.size() - i));
    std::swap(eligible[i], eligible[j]);
  }
  gap.markers.assign(eligible.begin(), eligible.begin() + static_cast<std::ptrdiff_t>(k));
  std::sort(gap.markers.begin(), gap.markers.end());
  return gap;
}

void punch_gap(engine::FrameMatrix& frames, const SimulatedGap& gap) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (gap.blackout) {
    frames.middleRows(gap.start_frame, gap.length_frames).setConstant(nan);
    return;
  }
  for (Eigen::Index m : gap.markers) {
    frames.block(gap.start_frame, 3 * m, gap.length_frames, 3).setConstant(nan);
  }
}

std::vector<PunchedTrial> simulate_repeat(const engine::FrameMatrix& frames,
                                          const GapPlanner& planner,
                                          const std::vector<GapRequest>& requests,
                                          Eigen::Index margin_frames,
                                          std::size_t max_gaps_per_trial, GapRng& rng) {
  struct Copy {
    std::vector<std::pair<Eigen::Index, Eigen::Index>> taken;
    std::vector<SimulatedGap> gaps;
  };
  std::vector<Copy> copies;
  for (std::size_t c = 0; c < requests.size(); ++c) {
    bool placed = false;
    for (Copy& copy : copies) {
      if (max_gaps_per_trial != 0 && copy.gaps.size() >= max_gaps_per_trial) continue;
      if (std::optional<SimulatedGap> gap =
              planner.draw(requests[c], margin_frames, copy.taken, rng)) {
        gap->condition = c;
        copy.taken.emplace_back(gap->start_frame, gap->start_frame + gap->length_frames - 1);
        copy.gaps.push_back(std::move(*gap));
        placed = true;
        break;
      }
    }
    if (placed) continue;
    Copy fresh;
    if (std::optional<SimulatedGap> gap =
            planner.draw(requests[c], margin_frames, fresh.taken, rng)) {
      gap->condition = c;
      fresh.taken.emplace_back(gap->start_frame, gap->start_frame + gap->length_frames - 1);
      fresh.gaps.push_back(std::move(*gap));
      copies.push_back(std::move(fresh));
    }
  }
  std::vector<PunchedTrial> trials;
  trials.reserve(copies.size());
  for (Copy& copy : copies) {
    PunchedTrial trial;
    trial.frames = frames;
    for (const SimulatedGap& gap : copy.gaps) punch_gap(trial.frames, gap);
    trial.gaps = std::move(copy.gaps);
    trials.push_back(std::move(trial));
  }
  return trials;
}

}  // namespace markerfill::app
