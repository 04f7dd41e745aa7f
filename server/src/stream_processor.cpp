#include "markerfill/server/stream_processor.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "markerfill/protocol/input_frame.hpp"
#include "markerfill/protocol/topic.hpp"
#include "markerfill/server/clock.hpp"
#include "markerfill/server/filler_introspection.hpp"

namespace markerfill::server {
namespace {

using protocol::MarkerState;
using protocol::TopicKind;

MarkerState wire_state(engine::SampleState state, bool smoothed) {
  switch (state) {
    case engine::SampleState::observed:
      return MarkerState::observed;
    case engine::SampleState::filled:
    case engine::SampleState::coasted:
      return smoothed ? MarkerState::filled_smoothed : MarkerState::filled_live;
    case engine::SampleState::unfillable:
      return MarkerState::unfillable;
    case engine::SampleState::missing:
      return MarkerState::missing;
  }
  return MarkerState::missing;
}

constexpr double nan = std::numeric_limits<double>::quiet_NaN();

// The wire's predictor bits of marker k: the engine's (protocol and engine share the values),
// or subspace for a filled sample of an engine that records none; 0 for samples not estimated.
std::uint8_t wire_predictors(const engine::StreamFrame& out, std::size_t k) {
  const engine::SampleState state = out.states[k];
  const bool estimated =
      state == engine::SampleState::filled || state == engine::SampleState::coasted;
  if (!estimated) return 0;
  if (k < out.predictors.size() && out.predictors[k] != 0) {
    return static_cast<std::uint8_t>(out.predictors[k] & protocol::predictor_bits_defined);
  }
  return protocol::predictor_subspace;
}

static_assert(protocol::predictor_subspace == engine::predictor_subspace &&
              protocol::predictor_relational == engine::predictor_relational &&
              protocol::predictor_spline == engine::predictor_spline &&
              protocol::predictor_local == engine::predictor_local &&
              protocol::predictor_exemplar == engine::predictor_exemplar);

}  // namespace

StreamProcessor::StreamProcessor(std::string stream, std::uint64_t session_id, const Config& config,
                                 Publisher& publisher, engine::RefitLauncher launcher)
    : stream_(std::move(stream)),
      session_id_(session_id),
      config_(config),
      publisher_(publisher),
      launcher_(std::move(launcher)) {
  for (TopicKind kind :
       {TopicKind::live, TopicKind::smoothed, TopicKind::meta, TopicKind::status, TopicKind::eos}) {
    topics_[static_cast<std::size_t>(kind)] = protocol::topic(stream_, kind);
  }
  out_frame_.stream = stream_;
  out_frame_.session_id = session_id_;
}

StreamProcessor::~StreamProcessor() {
  drop_filler();
}

void StreamProcessor::drop_filler() {
  if (retire_ && filler_) {
    retire_(std::move(filler_));
  } else {
    filler_.reset();
  }
}

bool StreamProcessor::needs_new_filler(const protocol::MetadataMessage& metadata) const {
  const bool same_model = metadata_ && metadata_->marker_names == metadata.marker_names &&
                          metadata_->rate_hz == metadata.rate_hz;
  return !same_model || !epoch_open_;
}

void StreamProcessor::start_epoch(std::unique_ptr<engine::StreamingFiller> prebuilt) {
  // Versions of the previous epoch (its models included) were all published before this.
  epoch_base_ = published_version_ + 1;
  model_version_ = 0;
  model_rank_ = 0;
  refits_ = 0;
  schedule_sent_ = 0;
  const auto coordinates = static_cast<Eigen::Index>(3 * metadata_->marker_names.size());
  if (prebuilt) {
    filler_ = std::move(prebuilt);
  } else {
    filler_ = std::make_unique<engine::StreamingFiller>(
        coordinates, stream_options(config_, metadata_->rate_hz), launcher_);
  }
  plausibility_ = InputPlausibility(config_.max_marker_speed_m_s, metadata_->rate_hz,
                                    metadata_->marker_names.size());
  epoch_open_ = true;
  sequence_tracker_.reset();
  ended_frame_count_.reset();
  ended_last_sequence_.reset();
}

void StreamProcessor::on_metadata(const protocol::MetadataMessage& metadata,
                                  std::unique_ptr<engine::StreamingFiller> prebuilt) {
  ++counters_.metadata_in;
  const bool same_model = metadata_ && metadata_->marker_names == metadata.marker_names &&
                          metadata_->rate_hz == metadata.rate_hz;
  if (!same_model && epoch_open_) {
    // The old model's window leaves before anything of the new marker set.
    flush();
    drop_filler();
    epoch_open_ = false;
    ++counters_.marker_set_changes;
  }
  // The wire carries millimetres only (the decoder enforces units == "mm"), the engine's unit.
  metadata_ = metadata;
  if (!epoch_open_) {
    start_epoch(std::move(prebuilt));
    publish_metadata();
  }
}

void StreamProcessor::reject_frame(const std::string& reason) {
  counters_.rejected_frames.add(reason);
}

bool StreamProcessor::check_sequence(std::uint64_t sequence) {
  last_sequence_verdict_ = sequence_tracker_.observe(sequence);
  const SequenceCounters& c = sequence_tracker_.counters();
  counters_.sequence_gaps = c.gaps;
  counters_.frames_lost = c.frames_lost;
  counters_.duplicates = c.duplicates;
  counters_.reordered = c.reordered;
  counters_.source_restarts = c.restarts;
  counters_.late = c.late;
  return accepted(last_sequence_verdict_);
}

void StreamProcessor::on_frame(protocol::FrameMessage& frame, Timestamp received) {
  ++counters_.frames_in;
  last_frame_steady_ns_ = received.steady_ns;
  // Receipt latency starts at our socket; this age shows the time spent queued before it.
  if (frame.capture_time_ns > 0) {
    receipt_age_.record(std::max<std::int64_t>(0, received.wall_ns - frame.capture_time_ns));
  }
  if (!metadata_) {
    reject_frame("no_metadata");
    return;
  }
  const std::size_t N = metadata_->marker_names.size();
  if (frame.marker_count() != N || frame.positions_mm.size() != 3 * N) {
    reject_frame("marker_count_mismatch");
    return;
  }

  // Implausible samples, judged on the raw coordinates before prepare_input_frame turns a
  // partly non-finite marker into a plain missing one.
  rejected_scratch_.clear();
  for (std::size_t k = 0; k < N; ++k) {
    if (frame.states[k] == MarkerState::missing) continue;
    int finite = 0;
    bool absurd = false;
    for (std::size_t c = 0; c < 3; ++c) {
      const double v = frame.positions_mm[3 * k + c];
      if (std::isfinite(v)) {
        ++finite;
        absurd = absurd || std::abs(v) > config_.max_abs_position_mm;
      }
    }
    if (finite == 1 || finite == 2) {
      counters_.rejected_samples.add("partly_non_finite");
      rejected_scratch_.push_back(static_cast<std::uint32_t>(k));
    } else if (absurd) {
      counters_.rejected_samples.add("absurd_magnitude");
      rejected_scratch_.push_back(static_cast<std::uint32_t>(k));
    }
  }
  if (const std::optional<protocol::InputFrameError> error = protocol::prepare_input_frame(frame)) {
    reject_frame(protocol::to_string(*error));
    return;
  }
  if (!check_sequence(frame.sequence)) return;
  if (frame.metadata_version != metadata_->metadata_version) ++counters_.stale_metadata_version;
  if (!epoch_open_) start_epoch();

  input_mm_.resize(static_cast<Eigen::Index>(3 * N));
  for (std::size_t i = 0; i < 3 * N; ++i) {
    input_mm_(static_cast<Eigen::Index>(i)) = frame.positions_mm[i];
  }
  for (std::uint32_t k : rejected_scratch_) input_mm_.segment(3 * k, 3).setConstant(nan);
  plausibility_.judge(input_mm_, last_sequence_verdict_ == SequenceVerdict::restart,
                      rejected_scratch_, counters_.rejected_samples);

  FrameInfo& info = pending_.emplace_back();
  info.index = filler_->frames_pushed();
  info.sequence = output_sequence_++;
  ++run_frames_published_;
  info.source_frame = frame.source_frame;
  info.capture_time_ns = frame.capture_time_ns;
  info.receive_time_ns = received.wall_ns;
  info.receive_steady_ns = received.steady_ns;
  info.rejected_markers = rejected_scratch_;
  info.source_filled_markers.clear();
  for (std::size_t k = 0; k < N; ++k) {
    if (frame.states[k] == MarkerState::source_filled) {
      info.source_filled_markers.push_back(static_cast<std::uint32_t>(k));
    }
  }

  smoothed_.clear();
  const engine::StreamFrame live = filler_->push(input_mm_, smoothed_);
  ++counters_.frames_accepted;
  publish_frame(live, info, false);
  publish_smoothed(smoothed_);
}

void StreamProcessor::publish_smoothed(std::vector<engine::StreamFrame>& smoothed) {
  for (const engine::StreamFrame& out : smoothed) {
    // The filler emits every index exactly once, in order, so the front is this frame.
    while (!pending_.empty() && pending_.front().index < out.index) pending_.pop_front();
    if (pending_.empty() || pending_.front().index != out.index) continue;
    publish_frame(out, pending_.front(), true);
    pending_.pop_front();
  }
  smoothed.clear();
}

std::uint32_t StreamProcessor::output_version_for(std::uint32_t model_version) const {
  return epoch_base_ + model_version;
}

void StreamProcessor::ensure_metadata_published(std::uint32_t output_version) {
  if (output_version <= published_version_) return;
  published_version_ = output_version;
  publish_metadata();
}

void StreamProcessor::publish_frame(const engine::StreamFrame& out, const FrameInfo& info,
                                    bool smoothed) {
  if (out.model_version > model_version_) {
    model_version_ = out.model_version;
    if (const std::shared_ptr<const engine::SubspaceModel>& m = filler_->model()) {
      model_rank_ = m->rank();
    }
    refits_ = filler_->refits();
  }
  const std::uint32_t version = output_version_for(out.model_version);
  ensure_metadata_published(version);

  const std::size_t N = out.states.size();
  protocol::FrameMessage& f = out_frame_;
  f.smoothed = smoothed;
  f.sequence = info.sequence;
  f.source_frame = info.source_frame;
  f.capture_time_ns = info.capture_time_ns;
  f.receive_time_ns = info.receive_time_ns;
  f.metadata_version = version;
  f.positions_mm.resize(3 * N);
  f.states.resize(N);
  f.sd_mm.resize(N);
  f.predictors.resize(N);
  for (std::size_t i = 0; i < 3 * N; ++i) {
    f.positions_mm[i] = out.positions(static_cast<Eigen::Index>(i));
  }
  for (std::size_t k = 0; k < N; ++k) {
    f.states[k] = wire_state(out.states[k], smoothed);
    f.sd_mm[k] = static_cast<float>(out.sd(static_cast<Eigen::Index>(k)));
    f.predictors[k] = wire_predictors(out, k);
  }
  for (std::uint32_t k : info.source_filled_markers) {
    if (f.states[k] == MarkerState::observed) f.states[k] = MarkerState::source_filled;
  }
  for (std::uint32_t k : info.rejected_markers) f.states[k] = MarkerState::input_rejected;
  if (N == 0) f.sd_mm.clear();  // an empty sd block is spelled by clearing has_sd

  f.publish_time_ns = wall_time_ns();
  const TopicKind kind = smoothed ? TopicKind::smoothed : TopicKind::live;
  if (!protocol::encode(f, buffer_).ok()) {
    ++(smoothed ? counters_.smoothed_dropped : counters_.live_dropped);
    return;
  }
  const bool sent = send(kind);
  const std::int64_t latency_ns = steady_time_ns() - info.receive_steady_ns;
  if (smoothed) {
    ++(sent ? counters_.smoothed_out : counters_.smoothed_dropped);
    if (sent) smoothed_latency_.record(latency_ns);
  } else {
    ++(sent ? counters_.live_out : counters_.live_dropped);
    if (sent) live_latency_.record(latency_ns);
  }
}

bool StreamProcessor::send(TopicKind kind) {
  return publisher_.publish(topics_[static_cast<std::size_t>(kind)], buffer_);
}

void StreamProcessor::flush() {
  if (!filler_) return;
  smoothed_.clear();
  filler_->flush(smoothed_);
  publish_smoothed(smoothed_);
}

void StreamProcessor::on_tick(std::int64_t now_steady_ns) {
  if (!filler_ || pending_.empty()) return;
  if (now_steady_ns - last_frame_steady_ns_ < config_.idle_timeout_ms * 1'000'000) return;
  ++counters_.idle_flushes;
  flush();
}

void StreamProcessor::on_end_of_stream(const protocol::EndOfStreamMessage& eos) {
  ++counters_.end_of_streams;
  flush();
  ended_frame_count_ = eos.frame_count;
  if (output_sequence_ > 0) {
    ended_last_sequence_ = output_sequence_ - 1;
  } else {
    ended_last_sequence_.reset();
  }
  // The status goes out before the EndOfStream too: a subscriber that stops at the end of
  // stream still gets the final counters and model schedule.
  publish_status(wall_time_ns());
  protocol::EndOfStreamMessage out = eos;
  out.stream = stream_;
  out.session_id = session_id_;
  // Subscribers check what they got against what we published, not what the producer sent.
  out.frame_count = run_frames_published_;
  run_frames_published_ = 0;
  if (protocol::encode(out, buffer_).ok()) {
    if (!send(TopicKind::eos)) ++counters_.other_dropped;
  }
  publish_status(wall_time_ns());
  // The next frame (with or without new metadata) starts a new model.
  drop_filler();
  epoch_open_ = false;
  sequence_tracker_.reset();
}

void StreamProcessor::on_malformed(protocol::DecodeError error) {
  counters_.malformed.add(protocol::to_string(error));
}

std::optional<protocol::MetadataMessage> StreamProcessor::output_metadata() const {
  if (!metadata_) return std::nullopt;
  protocol::MetadataMessage out = *metadata_;
  out.stream = stream_;
  out.session_id = session_id_;
  const std::uint32_t version = std::max(published_version_, epoch_base_);
  out.metadata_version = version;
  out.model_version = version - epoch_base_;
  out.model_state =
      out.model_version > 0 ? protocol::ModelState::ready : protocol::ModelState::collecting;
  return out;
}

void StreamProcessor::publish_metadata() {
  if (!metadata_) return;
  published_version_ = std::max(published_version_, epoch_base_);
  const std::optional<protocol::MetadataMessage> out = output_metadata();
  if (protocol::encode(*out, buffer_).ok()) {
    if (!send(TopicKind::meta)) ++counters_.other_dropped;
  }
}

nlohmann::json StreamProcessor::details() const {
  const StreamCounters& c = counters_;
  nlohmann::json model = {
      {"state", "none"}, {"version", model_version_}, {"rank", model_rank_}, {"refits", refits_}};
  if (metadata_) model["state"] = model_version_ > 0 ? "ready" : "collecting";
  nlohmann::json details = {
      {"frames_in", c.frames_in},
      {"frames_accepted", c.frames_accepted},
      {"live_out", c.live_out},
      {"smoothed_out", c.smoothed_out},
      {"dropped",
       {{"live", c.live_dropped}, {"smoothed", c.smoothed_dropped}, {"other", c.other_dropped}}},
      {"metadata_in", c.metadata_in},
      {"end_of_streams", c.end_of_streams},
      {"marker_set_changes", c.marker_set_changes},
      {"idle_flushes", c.idle_flushes},
      {"sequence",
       {{"gaps", c.sequence_gaps},
        {"frames_lost", c.frames_lost},
        {"duplicates", c.duplicates},
        {"reordered", c.reordered},
        {"restarts", c.source_restarts},
        {"late", c.late},
        {"stale_metadata_version", c.stale_metadata_version}}},
      {"malformed", c.malformed.to_json()},
      {"rejected_frames", c.rejected_frames.to_json()},
      {"rejected_samples", c.rejected_samples.to_json()},
      {"model", model},
      {"metadata_version", std::max(published_version_, epoch_base_)},
      {"pending_smoothed", pending_.size()},
      {"latency",
       {{"live", live_latency_.to_json()},
        {"smoothed", smoothed_latency_.to_json()},
        {"capture_to_receipt", receipt_age_.to_json()}}},
      {"next_sequence", output_sequence_},
  };
  if (ended_frame_count_) {
    nlohmann::json ended = {{"frame_count", *ended_frame_count_}, {"last_sequence", nullptr}};
    if (ended_last_sequence_) ended["last_sequence"] = *ended_last_sequence_;
    details["end_of_stream"] = ended;
  }
  if (metadata_) {
    details["marker_count"] = metadata_->marker_names.size();
    details["rate_hz"] = metadata_->rate_hz;
  }
  if (filler_) {
    details["lag_frames"] = filler_->options().lag_frames;
    details["warmup_frames"] = filler_->options().warmup_frames;
    // null until the engine reports late swaps (then 0 = the frame-count schedule was kept).
    const std::optional<std::int64_t> late = late_swaps_of(*filler_);
    details["late_swaps"] = late ? nlohmann::json(*late) : nlohmann::json();
    details["model"]["schedule"] = model_schedule_of(*filler_, 32, schedule_sent_);
  }
  return details;
}

protocol::StatusMessage StreamProcessor::status(std::int64_t now_ns) const {
  protocol::StatusMessage out;
  out.stream = stream_;
  out.session_id = session_id_;
  out.time_ns = now_ns;
  out.details = details();
  const nlohmann::json& model = out.details["model"];
  out.message = "frames in " + std::to_string(counters_.frames_in) + ", live " +
                std::to_string(counters_.live_out) + ", smoothed " +
                std::to_string(counters_.smoothed_out) + ", model " +
                model["state"].get<std::string>() + " v" + std::to_string(model_version_) +
                " rank " + model["rank"].dump();
  return out;
}

void StreamProcessor::publish_status(std::int64_t now_ns) {
  if (protocol::encode(status(now_ns), buffer_).ok()) {
    if (send(TopicKind::status)) {
      if (filler_) schedule_sent_ = model_schedule_size_of(*filler_);
    } else {
      ++counters_.other_dropped;
    }
  }
}

}  // namespace markerfill::server
