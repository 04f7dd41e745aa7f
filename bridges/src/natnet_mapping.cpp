#include "markerfill/bridges/natnet_mapping.hpp"

#include <cmath>
#include <limits>
#include <set>

namespace markerfill::bridges::natnet {

namespace {

// A label unique among `used` (protocol marker names are 1..255 bytes, no duplicates).
std::string unique_label(std::string label, std::set<std::string>& used) {
  if (label.size() > 240) label.resize(240);
  if (label.empty()) label = "marker";
  std::string candidate = label;
  for (int k = 2; used.count(candidate) != 0; ++k) candidate = label + "#" + std::to_string(k);
  used.insert(candidate);
  return candidate;
}

std::string printable(const std::string& text) {
  std::string out;
  for (char c : text) out += (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) ? '_' : c;
  return out;
}

}  // namespace

LabelTable::LabelTable(const ModelDefinitions& definitions) {
  std::set<std::string> used;
  auto add_model = [&](const std::string& name, std::int32_t id, std::size_t body_markers,
                       const std::vector<std::string>& body_marker_names) {
    if (id < 0 || id > 0xffff) return;
    const MarkerSetDescription* set = nullptr;
    for (const MarkerSetDescription& s : definitions.marker_sets) {
      if (s.name == name) {
        set = &s;
        break;
      }
    }
    const std::size_t count = set != nullptr ? set->marker_names.size() : body_markers;
    for (std::size_t k = 0; k < count && k < 0xffff; ++k) {
      std::string marker;
      if (set != nullptr) {
        marker = set->marker_names[k];
      } else if (k < body_marker_names.size()) {
        marker = body_marker_names[k];
      } else {
        marker = "Marker" + std::to_string(k + 1);
      }
      const std::uint32_t key =
          (static_cast<std::uint32_t>(id) << 16) | static_cast<std::uint32_t>(k + 1);
      if (index_.count(key) != 0) continue;
      index_[key] = static_cast<std::uint32_t>(labels_.size());
      labels_.push_back(unique_label(printable(name) + ":" + printable(marker), used));
    }
  };
  for (const RigidBodyDescription& body : definitions.rigid_bodies) {
    add_model(body.name, body.id, body.marker_offsets.size(), body.marker_names);
  }
  for (const SkeletonDescription& skeleton : definitions.skeletons) {
    add_model(skeleton.name, skeleton.id, 0, {});
  }
}

std::int64_t LabelTable::index_of(std::uint32_t labelled_marker_id) const {
  const auto found = index_.find(labelled_marker_id);
  return found == index_.end() ? -1 : static_cast<std::int64_t>(found->second);
}

FrameTally to_protocol_frame(const FrameOfData& frame, const LabelTable& table,
                             SourceFilledPolicy policy, protocol::FrameMessage& out) {
  const std::size_t n = table.labels().size();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  out.positions_mm.assign(3 * n, nan);
  out.states.assign(n, protocol::MarkerState::missing);
  FrameTally tally;
  for (const LabeledMarker& m : frame.labeled_markers) {
    if (m.unlabeled() || m.model_id() == 0) {
      ++tally.unlabeled;
      continue;
    }
    const std::int64_t k = table.index_of(m.id);
    if (k < 0) {
      ++tally.unknown;
      continue;
    }
    const auto slot = static_cast<std::size_t>(k);
    if (m.occluded()) {
      ++tally.occluded;
      continue;
    }
    const bool filled_by_source = m.model_solved() && !m.point_cloud_solved();
    if (filled_by_source) {
      ++tally.source_filled;
      if (policy == SourceFilledPolicy::missing) continue;
    }
    const double xyz[3] = {m.position.x, m.position.y, m.position.z};
    if (!(std::isfinite(xyz[0]) && std::isfinite(xyz[1]) && std::isfinite(xyz[2]))) continue;
    for (int a = 0; a < 3; ++a)
      out.positions_mm[3 * slot + static_cast<std::size_t>(a)] = 1000.0 * xyz[a];
    out.states[slot] = filled_by_source && policy == SourceFilledPolicy::source_filled
                           ? protocol::MarkerState::source_filled
                           : protocol::MarkerState::observed;
    if (!filled_by_source) ++tally.observed;
  }
  return tally;
}

std::int64_t CaptureClock::ticks_to_ns(std::uint64_t ticks) const {
  const std::uint64_t seconds = ticks / hz_;
  const std::uint64_t rest = ticks % hz_;
  return static_cast<std::int64_t>(seconds * 1'000'000'000ULL + (rest * 1'000'000'000ULL) / hz_);
}

std::int64_t CaptureClock::capture_time_ns(const FrameOfData& frame, std::int64_t receive_unix_ns) {
  std::int64_t exposure_ns = 0;
  std::int64_t transmit_ns = 0;
  if (hz_ > 0 && frame.mid_exposure_ticks != 0 &&
      frame.transmit_ticks >= frame.mid_exposure_ticks && frame.transmit_ticks < (1ULL << 62)) {
    exposure_ns = ticks_to_ns(frame.mid_exposure_ticks);
    transmit_ns = ticks_to_ns(frame.transmit_ticks);
  } else if (std::isfinite(frame.timestamp_s) && frame.timestamp_s >= 0.0 &&
             frame.timestamp_s < 1e9) {
    // Before NatNet 3.0: the frame's timestamp (seconds since the server started).
    exposure_ns = static_cast<std::int64_t>(std::llround(frame.timestamp_s * 1e9));
    transmit_ns = exposure_ns;
  } else {
    return receive_unix_ns;
  }
  return clock_.capture_time_ns(exposure_ns, transmit_ns, receive_unix_ns);
}

}  // namespace markerfill::bridges::natnet
