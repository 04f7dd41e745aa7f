#pragma once

#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include "markerfill/bridges/natnet_decoder.hpp"
#include "markerfill/bridges/source_clock.hpp"
#include "markerfill/protocol/frame.hpp"

namespace markerfill::bridges::natnet {

// Labelled markers of a NatNet session as our stream's markers. A labelled marker's id is
// (model id << 16 | marker id); the model is a rigid body or skeleton of that id, and marker
// k of it is entry k-1 of the marker set of the model's name. Its label is "Model:Marker"
// (Motive's own "asset:marker" naming). Unlabelled and unknown markers have no slot.
class LabelTable {
 public:
  LabelTable() = default;
  explicit LabelTable(const ModelDefinitions& definitions);

  [[nodiscard]] const std::vector<std::string>& labels() const { return labels_; }
  // Wire index of a labelled marker id, or -1.
  [[nodiscard]] std::int64_t index_of(std::uint32_t labelled_marker_id) const;

 private:
  std::vector<std::string> labels_;
  std::unordered_map<std::uint32_t, std::uint32_t> index_;
};

// What to do with a marker the source filled from its model (ModelSolved without
// PointCloudSolved).
enum class SourceFilledPolicy {
  source_filled,  // send it as source_filled: used as a measurement, published as the source's
  missing,        // drop the source's estimate; the daemon fills the marker itself
  observed,       // pass the source's estimate on as a plain measurement
};

// Per-frame tallies of the conversion.
struct FrameTally {
  std::uint32_t observed = 0;
  std::uint32_t occluded = 0;
  std::uint32_t source_filled = 0;
  std::uint32_t unlabeled = 0;
  std::uint32_t unknown = 0;  // labelled, but not in the table (model definitions are stale)
};

// Positions (m → mm), states; every marker of the table absent from the frame is missing.
// Sets positions_mm and states of `out` and returns the tally; other fields are the caller's.
FrameTally to_protocol_frame(const FrameOfData& frame, const LabelTable& table,
                             SourceFilledPolicy policy, protocol::FrameMessage& out);

// Server clock ticks as our capture time (Unix ns), through a SourceClock: the mid-exposure
// tick, anchored by the transmit tick (NatNet 3.0 and later), else the frame's timestamp; a
// frame with neither gets its receive time.
class CaptureClock {
 public:
  explicit CaptureClock(std::uint64_t ticks_per_second) : hz_(ticks_per_second) {}
  // Capture time of `frame` received at `receive_unix_ns`.
  std::int64_t capture_time_ns(const FrameOfData& frame, std::int64_t receive_unix_ns);
  [[nodiscard]] std::uint64_t anchors() const { return clock_.anchors(); }

 private:
  [[nodiscard]] std::int64_t ticks_to_ns(std::uint64_t ticks) const;
  std::uint64_t hz_;
  SourceClock clock_;
};

}  // namespace markerfill::bridges::natnet
