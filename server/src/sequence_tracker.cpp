#include "markerfill/server/sequence_tracker.hpp"

#include <algorithm>
#include <limits>
#include <utility>

namespace markerfill::server {
namespace {

constexpr std::uint64_t max_count = std::numeric_limits<std::uint64_t>::max();

void saturating_add(std::uint64_t& counter, std::uint64_t n) {
  counter = n > max_count - counter ? max_count : counter + n;
}

}  // namespace

const char* to_string(SequenceVerdict verdict) {
  switch (verdict) {
    case SequenceVerdict::first:
      return "first";
    case SequenceVerdict::in_order:
      return "in_order";
    case SequenceVerdict::gap:
      return "gap";
    case SequenceVerdict::restart:
      return "restart";
    case SequenceVerdict::reordered:
      return "reordered";
    case SequenceVerdict::duplicate:
      return "duplicate";
    case SequenceVerdict::late:
      return "late";
  }
  return "unknown";
}

SequenceTracker::SequenceTracker(std::uint64_t reorder_window, std::uint64_t forward_window)
    : reorder_window_(std::min<std::uint64_t>(reorder_window, 63)),
      forward_window_(std::max<std::uint64_t>(forward_window, 1)) {}

void SequenceTracker::restart_at(std::uint64_t sequence) {
  saturating_add(counters_.restarts, 1);
  previous_valid_ = true;
  previous_start_ = start_;
  previous_newest_ = newest_;
  previous_mask_ = seen_mask_;
  start_at(sequence);
}

void SequenceTracker::start_at(std::uint64_t sequence) {
  started_ = true;
  start_ = sequence;
  newest_ = sequence;
  seen_mask_ = 1;
}

SequenceVerdict SequenceTracker::observe(std::uint64_t sequence) {
  if (!started_) {
    start_at(sequence);
    return SequenceVerdict::first;
  }
  // The frame right after a restart continues the run before it (and not the new one): the
  // restart frame was a stray, so judge this one against the previous run.
  const bool just_restarted = previous_valid_;
  previous_valid_ = false;
  const std::uint64_t unconfirmed_lost = std::exchange(unconfirmed_lost_, 0);
  const bool after_late = std::exchange(late_candidate_valid_, false);
  if (just_restarted && sequence != newest_ + 1 && sequence > previous_newest_ &&
      sequence - previous_newest_ <= forward_window_) {
    start_ = previous_start_;
    newest_ = previous_newest_;
    seen_mask_ = previous_mask_;
  } else if (unconfirmed_lost > 0 && sequence > newest_) {
    // The run goes on from the jump: it was a real gap.
    saturating_add(counters_.gaps, 1);
    saturating_add(counters_.frames_lost, unconfirmed_lost);
  }
  if (sequence > newest_) {
    const std::uint64_t ahead = sequence - newest_;  // ≥ 1, no overflow
    if (ahead > forward_window_) {
      restart_at(sequence);
      return SequenceVerdict::restart;
    }
    if (ahead > confirmed_gap_frames) {
      // A long jump may be one stray frame: its frames count as lost only once the next frame
      // continues from it; a next frame that continues the run before it takes that run back.
      previous_valid_ = true;
      previous_start_ = start_;
      previous_newest_ = newest_;
      previous_mask_ = seen_mask_;
      unconfirmed_lost_ = ahead - 1;
      seen_mask_ = ahead >= 64 ? 1 : (seen_mask_ << ahead) | 1;
      newest_ = sequence;
      return SequenceVerdict::gap;
    }
    seen_mask_ = ahead >= 64 ? 1 : (seen_mask_ << ahead) | 1;
    newest_ = sequence;
    if (ahead == 1) return SequenceVerdict::in_order;
    saturating_add(counters_.gaps, 1);
    saturating_add(counters_.frames_lost, ahead - 1);
    return SequenceVerdict::gap;
  }
  const std::uint64_t behind = newest_ - sequence;  // 0 = the newest again
  // A producer starting over from 0 (even after only a few frames).
  if (sequence == 0 && behind > 0 && start_ == 0) {
    restart_at(sequence);
    return SequenceVerdict::restart;
  }
  // Out of the window: a frame that late would go out of order, unless the producer restarted
  // there (its next frame follows it).
  if (behind > reorder_window_) {
    if (after_late && sequence == late_candidate_ + 1) {
      restart_at(sequence);
      return SequenceVerdict::restart;
    }
    late_candidate_valid_ = true;
    late_candidate_ = sequence;
    saturating_add(counters_.late, 1);
    return SequenceVerdict::late;
  }
  const std::uint64_t bit = std::uint64_t{1} << behind;
  if ((seen_mask_ & bit) != 0) {
    saturating_add(counters_.duplicates, 1);
    return SequenceVerdict::duplicate;
  }
  seen_mask_ |= bit;
  saturating_add(counters_.reordered, 1);
  // It was counted lost when the sequence jumped past it (unless it precedes the start).
  if (sequence > start_ && counters_.frames_lost > 0 && counters_.frames_lost != max_count) {
    --counters_.frames_lost;
  }
  return SequenceVerdict::reordered;
}

}  // namespace markerfill::server
