#pragma once

#include <cstdint>

namespace markerfill::server {

// What the daemon does with one producer frame, judged by its sequence number alone.
enum class SequenceVerdict : std::uint8_t {
  first,      // first frame since the stream (or its model) started: accepted
  in_order,   // the expected next sequence: accepted
  gap,        // ahead by 2..forward_window: accepted, the skipped ones counted lost
  restart,    // out of window (either way) or back to 0: a discontinuity, accepted
  reordered,  // late, within reorder_window, not seen before: dropped (the filter is causal)
  duplicate,  // within reorder_window and already seen: dropped
  late,       // behind by more than reorder_window: dropped, unless the next frame follows it
};

[[nodiscard]] const char* to_string(SequenceVerdict verdict);
[[nodiscard]] constexpr bool accepted(SequenceVerdict verdict) {
  return verdict != SequenceVerdict::reordered && verdict != SequenceVerdict::duplicate &&
         verdict != SequenceVerdict::late;
}

// Counts of the verdicts; every counter saturates at UINT64_MAX instead of wrapping.
struct SequenceCounters {
  std::uint64_t gaps = 0;
  std::uint64_t frames_lost = 0;  // skipped by gaps, less the ones that arrived late after all
  std::uint64_t duplicates = 0;
  std::uint64_t reordered = 0;
  std::uint64_t restarts = 0;
  std::uint64_t late = 0;  // behind the reorder window and not followed: dropped
};

// The sequence policy of protocol/README.md ("Sequence numbers"). One frame can neither
// poison a stream (an out-of-window jump restarts the expectation, it does not become the
// bar every later frame must clear) nor make the frames_lost counter wrap.
class SequenceTracker {
 public:
  // reorder_window ≤ 63 (a bit mask of the sequences seen behind the newest one).
  static constexpr std::uint64_t default_reorder_window = 5;
  static constexpr std::uint64_t default_forward_window = 10'000;
  // Jumps ahead by more than this count as lost only when the next frame confirms them.
  static constexpr std::uint64_t confirmed_gap_frames = 64;

  explicit SequenceTracker(std::uint64_t reorder_window = default_reorder_window,
                           std::uint64_t forward_window = default_forward_window);

  SequenceVerdict observe(std::uint64_t sequence);
  // Forgets the expectation (a new model or end of stream); counters are kept.
  void reset() {
    started_ = false;
    previous_valid_ = false;
    unconfirmed_lost_ = 0;
    late_candidate_valid_ = false;
  }

  [[nodiscard]] const SequenceCounters& counters() const { return counters_; }
  [[nodiscard]] std::uint64_t reorder_window() const { return reorder_window_; }
  [[nodiscard]] std::uint64_t forward_window() const { return forward_window_; }

 private:
  void start_at(std::uint64_t sequence);
  void restart_at(std::uint64_t sequence);

  std::uint64_t reorder_window_;
  std::uint64_t forward_window_;
  bool started_ = false;
  std::uint64_t start_ = 0;   // the sequence of the last (re)start
  std::uint64_t newest_ = 0;  // the highest accepted sequence since the last (re)start
  // Bit i set: sequence newest_ - i was seen (bit 0 = newest_ itself).
  std::uint64_t seen_mask_ = 0;
  // The run before the last restart, for one frame (see observe).
  bool previous_valid_ = false;
  std::uint64_t previous_start_ = 0;
  std::uint64_t previous_newest_ = 0;
  std::uint64_t previous_mask_ = 0;
  std::uint64_t unconfirmed_lost_ = 0;  // frames a long jump skipped, until the next frame
  bool late_candidate_valid_ = false;   // the previous frame was dropped as late:
  std::uint64_t late_candidate_ = 0;    // a producer restart there if the next one follows it
  SequenceCounters counters_;
};

}  // namespace markerfill::server
