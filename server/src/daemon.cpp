#include "markerfill/server/daemon.hpp"

#include <malloc.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <functional>
#include <random>
#include <thread>

#include "markerfill/protocol/control.hpp"
#include "markerfill/protocol/end_of_stream.hpp"
#include "markerfill/protocol/header.hpp"
#include "markerfill/protocol/metadata.hpp"
#include "markerfill/protocol/status.hpp"
#include "markerfill/protocol/topic.hpp"
#include "markerfill/server/clock.hpp"
#include "markerfill/server/redis_worker.hpp"

namespace markerfill::server {
namespace {

using SteadyClock = std::chrono::steady_clock;

std::uint64_t make_session_id() {
  std::random_device device;
  std::uint64_t id = 0;
  while (id == 0) id = (std::uint64_t{device()} << 32) ^ std::uint64_t{device()};
  return id;
}

// A timer re-armed after each expiry; its next expiry bounds the poll timeout.
class PeriodicTimer {
 public:
  PeriodicTimer(boost::asio::io_context& io, std::chrono::milliseconds period,
                std::function<void()> action)
      : timer_(io), period_(period), action_(std::move(action)) {}

  void start() {
    timer_.expires_after(period_);
    timer_.async_wait([this](const boost::system::error_code& error) {
      if (error) return;
      action_();
      start();
    });
  }
  [[nodiscard]] SteadyClock::time_point expiry() const { return timer_.expiry(); }

 private:
  boost::asio::steady_timer timer_;
  std::chrono::milliseconds period_;
  std::function<void()> action_;
};

std::span<const std::byte> bytes_of(const zmq::message_t& message) {
  return {static_cast<const std::byte*>(message.data()), message.size()};
}

// The per-frame filter and smoother work allocates and frees blocks of tens to hundreds of kB
// (d × d and D × d matrices); with glibc's defaults each such block at the top of the heap is
// returned to the kernel on free and faulted in again on the next frame (docs/streaming.md,
// "Daemon end to end"). The daemon keeps its heap instead: memory stays at its high-water mark,
// which is bounded.
void keep_heap() {
  (void)mallopt(M_MMAP_THRESHOLD, 32 << 20);
  (void)mallopt(M_TRIM_THRESHOLD, 256 << 20);
}

constexpr std::chrono::milliseconds max_poll_wait{50};
// Input waits this long after the daemon starts listening, so that subscribers started with it
// (reconnecting every 5 ms, or ZeroMQ's default 100 ms) are subscribed before the first output:
// PUB/SUB cannot deliver what was published before a subscription arrived.
constexpr std::chrono::milliseconds subscriber_join_window{250};
constexpr int max_messages_per_wakeup = 256;  // bounds the time between timer checks
// So does this, for large streams (a full batch of hundreds of markers lasts far longer than a
// poll period): a signal and the timers are handled between batches.
constexpr std::chrono::milliseconds max_work_per_wakeup{20};
constexpr std::size_t max_sinks = 16;
// What one stream being built may hold of its input until it is ready (then it is refused
// as opening_queue_full): more than a build takes at any realtime rate, bounded memory.
constexpr std::size_t max_opening_queue_messages = 8192;
constexpr std::size_t max_opening_queue_bytes = std::size_t{64} << 20;
// Fillers of at most this many markers are built in place: their build is shorter than a
// hand-off to the builder, and the stream is ready (or ended) before the next message.
constexpr std::size_t max_inline_build_markers = 32;
// At shutdown, builds still running get this long to finish so their queued input is processed.
constexpr std::chrono::milliseconds shutdown_build_wait{2000};
// At shutdown, the input already queued is processed for at most this long (what is left then
// is counted and logged): the exit stays under a second.
constexpr std::chrono::milliseconds shutdown_drain_wait{600};
// The input is drained once no message came for this long.
constexpr std::chrono::milliseconds shutdown_quiet{10};

}  // namespace

Daemon::Daemon(Config config)
    : config_(std::move(config)),
      session_id_(make_session_id()),
      context_(1),
      input_(context_, zmq::socket_type::pull),
      admission_(config_) {
  keep_heap();
  spdlog::set_level(spdlog::level::from_str(config_.log_level));
  auto xpub = std::make_unique<XpubSink>(context_, output_hwm_messages(config_),
                                         config_.output_queue_budget_bytes);
  xpub_ = xpub.get();
  attach(std::move(xpub));
}

Daemon::~Daemon() {
  streams_.clear();  // fits still running are not waited for (FitLauncher)
}

void Daemon::attach(std::unique_ptr<OutputSink> sink) {
  fanout_.attach(*sink);
  sinks_.push_back(std::move(sink));
}

Expected<void, Error> Daemon::bind() {
  try {
    // The decoder counts messages above max_message_bytes as too_large; ZeroMQ itself drops
    // (and disconnects) anything above twice that, so nothing larger is ever buffered.
    input_.set(zmq::sockopt::maxmsgsize, static_cast<std::int64_t>(2 * config_.max_message_bytes));
    input_.set(zmq::sockopt::rcvhwm, config_.input_hwm);
    input_.set(zmq::sockopt::linger, 0);
  } catch (const zmq::error_t& error) {
    return Error{std::string("cannot configure sockets: ") + error.what()};
  }
  if (Expected<void, Error> curve =
          curve_.configure(config_, context_, input_, *xpub_->poll_socket());
      !curve) {
    return curve;
  }
  try {
    input_.bind(config_.input_endpoint);
  } catch (const zmq::error_t& error) {
    return Error{"cannot bind input " + config_.input_endpoint + ": " + error.what()};
  }
  input_endpoint_ = input_.get(zmq::sockopt::last_endpoint);
  return xpub_->bind(config_.output_endpoint);
}

StreamProcessor* Daemon::find_stream(std::string_view stream) {
  const auto it = streams_.find(stream);
  return it == streams_.end() ? nullptr : it->second.get();
}

void Daemon::count_malformed(protocol::DecodeError error, std::string_view stream) {
  const std::string reason = protocol::to_string(error);
  counters_.malformed.add(reason);
  if (StreamProcessor* processor = find_stream(stream)) processor->on_malformed(error);
  std::uint64_t suppressed = 0;
  if (log_limiter_.allow("malformed " + reason, steady_time_ns(), suppressed)) {
    spdlog::warn("malformed input message: {}{}{} ({} more suppressed)", reason,
                 stream.empty() ? "" : " on stream ", stream, suppressed);
  }
}

void Daemon::count_rejected(const std::string& reason, std::string_view stream) {
  counters_.rejected.add(reason);
  std::uint64_t suppressed = 0;
  if (log_limiter_.allow("rejected " + reason, steady_time_ns(), suppressed)) {
    spdlog::warn("rejected input message: {} on stream '{}' ({} more suppressed)", reason, stream,
                 suppressed);
  }
}

void Daemon::reject_input(const std::string& reason, const protocol::MessageHeader& header) {
  count_rejected(reason, header.stream);
  frame_notices_.rejected(header.stream, reason, message_owner(*current_message_), header.type,
                          bytes_of(*current_message_), received_.steady_ns, received_.wall_ns);
}

void Daemon::handle_input(const zmq::message_t& message) {
  ++counters_.messages_in;
  dispatch_input(message, Timestamp::now());
}

void Daemon::dispatch_input(const zmq::message_t& message, Timestamp received) {
  received_ = received;
  protocol::DecodeOptions options;
  options.max_message_bytes = config_.max_message_bytes;
  current_message_ = &message;
  try {
    protocol::dispatch(bytes_of(message), *this, input_frame_, options);
  } catch (const std::exception& error) {
    counters_.rejected.add("internal_error");
    std::uint64_t suppressed = 0;
    if (log_limiter_.allow("internal_error", steady_time_ns(), suppressed)) {
      spdlog::error("internal error handling an input message: {} ({} more suppressed)",
                    error.what(), suppressed);
    }
  }
}

void Daemon::queue_for_opening(Opening& opening, std::string_view stream) {
  const std::size_t bytes = current_message_->size();
  if (opening.queue.size() >= max_opening_queue_messages ||
      opening.queued_bytes + bytes > max_opening_queue_bytes) {
    ++counters_.openings.queue_full;
    count_rejected("opening_queue_full", stream);
    return;
  }
  QueuedInput& queued = opening.queue.emplace_back();
  // zmq_msg_copy shares the content and keeps the peer properties (message_owner).
  if (zmq_msg_copy(queued.message.handle(), const_cast<zmq_msg_t*>(current_message_->handle())) !=
      0) {
    opening.queue.pop_back();
    ++counters_.openings.queue_full;
    count_rejected("opening_queue_full", stream);
    return;
  }
  queued.received = received_;
  opening.queued_bytes += bytes;
  ++counters_.openings.queued;
}

void Daemon::start_opening(std::string_view stream, const protocol::MetadataMessage& metadata) {
  Opening opening;
  opening.id = next_opening_id_++;
  opening.metadata = metadata;
  opening.started_steady_ns = received_.steady_ns;
  StreamBuilder::Job job;
  job.id = opening.id;
  job.stream = std::string(stream);
  job.coordinates = static_cast<Eigen::Index>(3 * metadata.marker_names.size());
  job.options = stream_options(config_, metadata.rate_hz);
  job.launcher = fits_.launcher();
  ++counters_.openings.requested;
  openings_.insert_or_assign(std::string(stream), std::move(opening));
  builder_.submit(std::move(job));
}

void Daemon::collect_built() {
  for (StreamBuilder::Built& built : builder_.take_done()) {
    const auto it = openings_.find(built.stream);
    if (it == openings_.end() || it->second.id != built.id) {
      builder_.retire(std::move(built.filler));  // the stream went away meanwhile
      continue;
    }
    Opening opening = std::move(it->second);
    openings_.erase(it);
    StreamProcessor* processor = find_stream(built.stream);
    const std::int64_t now_ns = steady_time_ns();
    counters_.openings.max_build_ns = std::max(counters_.openings.max_build_ns, built.build_ns);
    if (!built.filler || processor == nullptr) {
      ++counters_.openings.failed;
      spdlog::error("stream {} could not be built: {}", built.stream,
                    built.error.empty() ? "stream gone" : built.error);
      count_rejected("stream_build_failed", built.stream);
      publish_rejection_notice(fanout_, session_id_, built.stream, "stream_build_failed",
                               opening.metadata, wall_time_ns());
      for (std::size_t i = 0; i < opening.queue.size(); ++i) {
        count_rejected("stream_build_failed", built.stream);
      }
      admission_.release(built.stream);
      ended_streams_.erase(built.stream);
      if (const auto p = streams_.find(built.stream); p != streams_.end()) streams_.erase(p);
      continue;
    }
    ++counters_.openings.built;
    counters_.openings.max_wait_ns =
        std::max(counters_.openings.max_wait_ns, now_ns - opening.started_steady_ns);
    const bool new_stream = !processor->has_metadata();
    processor->on_metadata(opening.metadata, std::move(built.filler));
    spdlog::info("{} {}: {} markers at {} Hz (built in {:.1f} ms, {} messages queued meanwhile)",
                 new_stream ? "new stream" : "stream reopened", built.stream,
                 opening.metadata.marker_names.size(), opening.metadata.rate_hz,
                 static_cast<double>(built.build_ns) / 1e6, opening.queue.size());
    // In arrival order; a queued metadata that opens the stream again queues the rest anew.
    for (QueuedInput& queued : opening.queue) dispatch_input(queued.message, queued.received);
    if (StreamProcessor* ready = find_stream(built.stream)) ready->mark_active(steady_time_ns());
  }
}

bool Daemon::wants(const protocol::MessageHeader& header) {
  if (header.type == protocol::MessageType::frame ||
      header.type == protocol::MessageType::end_of_stream ||
      header.type == protocol::MessageType::metadata) {
    if (const auto opening = openings_.find(header.stream); opening != openings_.end()) {
      if (!admission_.may_feed(header.stream, message_owner(*current_message_))) {
        if (header.type == protocol::MessageType::metadata) {
          count_rejected("not_stream_owner", header.stream);
        } else {
          reject_input("not_stream_owner", header);
        }
        return false;
      }
      if (header.type == protocol::MessageType::frame) {
        admission_.touch(header.stream, received_.steady_ns);
      }
      queue_for_opening(opening->second, header.stream);
      return false;
    }
  }
  switch (header.type) {
    case protocol::MessageType::frame:
    case protocol::MessageType::end_of_stream:
      if (find_stream(header.stream) == nullptr) {
        reject_input("unknown_stream", header);
        return false;
      }
      if (ended_streams_.contains(header.stream) && !admission_.admitted(header.stream)) {
        reject_input("stream_ended", header);  // a new run starts with metadata
        return false;
      }
      if (!admission_.may_feed(header.stream, message_owner(*current_message_))) {
        reject_input("not_stream_owner", header);
        return false;
      }
      if (header.type == protocol::MessageType::frame) {
        admission_.touch(header.stream, received_.steady_ns);
      }
      return true;
    case protocol::MessageType::status:
      count_rejected("unexpected_status", header.stream);
      return false;
    case protocol::MessageType::metadata:
    case protocol::MessageType::control:
      return true;
  }
  return false;
}

void Daemon::on_malformed(const protocol::MessageHeader* header, protocol::DecodeError error) {
  count_malformed(error, header != nullptr ? header->stream : std::string_view());
}

void Daemon::on_frame(const protocol::MessageHeader& header, protocol::FrameMessage& frame) {
  find_stream(header.stream)->on_frame(frame, received_);
}

void Daemon::on_metadata(const protocol::MessageHeader& header,
                         protocol::MetadataMessage& metadata) {
  const std::string_view stream = header.stream;
  // Rejections of a stream's metadata are also told to its <stream>/status subscribers.
  const auto reject_stream = [&](const std::string& reason) {
    count_rejected(reason, stream);
    publish_rejection_notice(fanout_, session_id_, stream, reason, metadata, received_.wall_ns);
  };
  if (static_cast<std::int64_t>(metadata.marker_names.size()) > config_.max_markers) {
    reject_stream("too_many_markers");
    return;
  }
  if (metadata.rate_hz > config_.max_rate_hz) {
    reject_stream("rate_too_high");
    return;
  }
  StreamProcessor* processor = find_stream(stream);
  if ((processor == nullptr || ended_streams_.contains(stream)) &&
      static_cast<std::int64_t>(streams_.size() - ended_streams_.size()) >= config_.max_streams) {
    reject_stream("too_many_streams");
    return;
  }
  const std::string owner(message_owner(*current_message_));
  // Opening a stream builds a filler, O(markers²) time and memory: rate-limited per peer.
  const bool opening = processor == nullptr || processor->needs_new_filler(metadata);
  if (opening && admission_.may_feed(stream, owner) &&
      !admission_.allow_opening(owner, received_.steady_ns)) {
    ++counters_.openings.rate_limited;
    reject_stream("stream_open_rate");
    return;
  }
  if (const auto reason =
          admission_.admit_metadata(stream, owner, metadata.marker_names.size(), metadata.rate_hz,
                                    current_message_->size(), received_.steady_ns);
      !reason) {
    reject_stream(reason.error().message);
    return;
  }
  if (const auto ended = ended_streams_.find(stream); ended != ended_streams_.end()) {
    ended_streams_.erase(ended);
  }
  if (processor == nullptr) {
    // Ended streams linger only for their final status; a new one takes the room first.
    while (static_cast<std::int64_t>(streams_.size()) >= config_.max_streams &&
           !ended_streams_.empty()) {
      streams_.erase(streams_.find(ended_streams_.begin()->first));
      ended_streams_.erase(ended_streams_.begin());
    }
    auto created = std::make_unique<StreamProcessor>(std::string(stream), session_id_, config_,
                                                     fanout_, fits_.launcher());
    created->set_retire([this](std::unique_ptr<engine::StreamingFiller> filler) {
      builder_.retire(std::move(filler));
    });
    processor = created.get();
    streams_.emplace(std::string(stream), std::move(created));
  }
  if (opening && metadata.marker_names.size() > max_inline_build_markers) {
    start_opening(stream, metadata);  // on_metadata once its filler is built
    return;
  }
  if (opening) {
    ++counters_.openings.requested;
    ++counters_.openings.built;
    if (!processor->has_metadata()) {
      spdlog::info("new stream {}: {} markers at {} Hz", stream, metadata.marker_names.size(),
                   metadata.rate_hz);
    }
  }
  processor->on_metadata(metadata);
}

void Daemon::on_end_of_stream(const protocol::MessageHeader& header,
                              protocol::EndOfStreamMessage& eos) {
  StreamProcessor* processor = find_stream(header.stream);
  processor->on_end_of_stream(eos);
  spdlog::info("end of stream {}: {}", header.stream, processor->status(wall_time_ns()).message);
  // The slot, budget and ownership are free now; the processor (its model already freed) stays
  // stream_release_ms so its statuses still tell late subscribers where the stream ended.
  admission_.release(header.stream);
  ended_streams_.insert_or_assign(std::string(header.stream), received_.steady_ns);
}

void Daemon::on_control(const protocol::MessageHeader& header, protocol::ControlMessage& control) {
  ++counters_.controls;
  const std::string_view stream = header.stream;
  const std::int64_t now_ns = wall_time_ns();
  auto answer = [&](StreamProcessor& processor) {
    if (control.request == protocol::ControlRequest::metadata) {
      processor.publish_metadata();
    } else {
      processor.publish_status(now_ns);
    }
  };
  if (stream.empty()) {
    for (auto& [name, processor] : streams_) answer(*processor);
    if (control.request == protocol::ControlRequest::status) publish_daemon_status(now_ns, "");
    return;
  }
  StreamProcessor* processor = find_stream(stream);
  if (processor == nullptr) {
    count_rejected("unknown_stream", stream);
    return;
  }
  answer(*processor);
}

void Daemon::handle_subscription(std::string_view prefix) {
  // A new subscriber gets the metadata it subscribed to right away, not at the next period.
  for (auto& [name, processor] : streams_) {
    if (processor->has_metadata() &&
        protocol::topic(name, protocol::TopicKind::meta).starts_with(prefix)) {
      processor->publish_metadata();
    }
  }
  if (protocol::daemon_status_topic.starts_with(prefix)) {
    publish_daemon_status(wall_time_ns(), "");
  }
}

void Daemon::publish_daemon_status(std::int64_t now_ns, std::string_view message) {
  protocol::StatusMessage status;
  status.session_id = session_id_;
  status.time_ns = now_ns;
  status.message = std::string(message);
  nlohmann::json names = nlohmann::json::array();  // open streams
  nlohmann::json ended = nlohmann::json::array();  // ended, kept for their final status
  for (const auto& [name, processor] : streams_) {
    (ended_streams_.contains(name) ? ended : names).push_back(name);
  }
  nlohmann::json outputs = nlohmann::json::array();
  for (const auto& sink : sinks_) outputs.push_back(sink->status());
  status.details = {
      {"uptime_ns", steady_time_ns() - started_steady_ns_},
      {"input_endpoint", input_endpoint_},
      {"output_endpoint", xpub_->endpoint()},
      {"streams", names},
      {"ended_streams", ended},
      {"messages_in", counters_.messages_in},
      {"controls", counters_.controls},
      {"subscriptions", xpub_->counters().subscriptions},
      {"published", xpub_->counters().published},
      {"outputs", outputs},
      {"malformed", counters_.malformed.to_json()},
      {"rejected", counters_.rejected.to_json()},
      {"input_queue",
       {{"depth", counters_.input_queue_depth}, {"max_depth", counters_.input_queue_max_depth}}},
      {"auth", curve_.to_json()},
      {"admission", admission_.to_json()},
      {"openings",
       {{"requested", counters_.openings.requested},
        {"built", counters_.openings.built},
        {"building", openings_.size()},
        {"failed", counters_.openings.failed},
        {"rate_limited", counters_.openings.rate_limited},
        {"queued", counters_.openings.queued},
        {"queue_full", counters_.openings.queue_full},
        {"max_build_ns", counters_.openings.max_build_ns},
        {"max_wait_ns", counters_.openings.max_wait_ns}}},
  };
  if (protocol::encode(status, buffer_).ok()) {
    (void)fanout_.publish(protocol::daemon_status_topic, buffer_);
  }
}

void Daemon::log_status() const {
  spdlog::info("status: {} streams, {} messages in, {} malformed, {} rejected, {} published",
               streams_.size(), counters_.messages_in, counters_.malformed.total(),
               counters_.rejected.total(), xpub_->counters().published);
  for (const auto& [name, processor] : streams_) {
    const StreamCounters& c = processor->counters();
    const protocol::LatencyHistogram& live = processor->live_latency();
    spdlog::info(
        "stream {}: {}; malformed {}, rejected frames {} samples {}, not published {}, "
        "live latency p50 {} ns p99 {} ns p99.9 {} ns max {} ns",
        name, processor->status(wall_time_ns()).message, c.malformed.total(),
        c.rejected_frames.total(), c.rejected_samples.total(),
        c.live_dropped + c.smoothed_dropped + c.other_dropped, live.quantile_ns(0.5),
        live.quantile_ns(0.99), live.quantile_ns(0.999), live.max_ns());
  }
}

int Daemon::run() {
  started_ns_ = wall_time_ns();
  started_steady_ns_ = steady_time_ns();
  boost::asio::io_context io;
  auto work = boost::asio::make_work_guard(io);
  std::optional<boost::asio::signal_set> signals;
  if (config_.handle_signals) {
    signals.emplace(io, SIGINT, SIGTERM);
    signals->async_wait([this](const boost::system::error_code& error, int signal_number) {
      if (error) return;
      spdlog::info("signal {}: stopping", signal_number);
      request_stop();
    });
  }
  std::vector<std::unique_ptr<PeriodicTimer>> timers;
  timers.push_back(std::make_unique<PeriodicTimer>(
      io, std::chrono::milliseconds(config_.status_interval_ms), [this] {
        const std::int64_t now_ns = wall_time_ns();
        for (auto& [name, processor] : streams_) processor->publish_status(now_ns);
        frame_notices_.flush(steady_time_ns(), now_ns);
        publish_daemon_status(now_ns, "");
        log_status();
        counters_.input_queue_max_depth = counters_.input_queue_depth;
      }));
  timers.push_back(std::make_unique<PeriodicTimer>(
      io, std::chrono::milliseconds(config_.metadata_interval_ms), [this] {
        for (auto& [name, processor] : streams_) processor->publish_metadata();
      }));
  const std::int64_t tick_ms = std::clamp<std::int64_t>(config_.idle_timeout_ms / 4, 1, 100);
  timers.push_back(std::make_unique<PeriodicTimer>(io, std::chrono::milliseconds(tick_ms), [this] {
    const std::int64_t now_ns = steady_time_ns();
    xpub_->check_queues();
    for (auto& [name, processor] : streams_) processor->on_tick(now_ns);
    for (const std::string& name : admission_.idle_streams(now_ns)) {
      // Waiting for its build is not idleness: its input is held for it.
      if (openings_.contains(name)) {
        admission_.touch(name, now_ns);
        continue;
      }
      spdlog::info("stream {} idle for {} ms: released", name, config_.stream_release_ms);
      if (const auto it = streams_.find(name); it != streams_.end()) {
        it->second->flush();
        it->second->publish_status(wall_time_ns());
        streams_.erase(it);
      }
      admission_.release(name);
    }
    const std::int64_t release_ns = config_.stream_release_ms * 1'000'000;
    for (auto it = ended_streams_.begin(); it != ended_streams_.end();) {
      if (now_ns - it->second < release_ns) {
        ++it;
        continue;
      }
      streams_.erase(streams_.find(it->first));
      it = ended_streams_.erase(it);
    }
  }));
  for (auto& timer : timers) timer->start();

  spdlog::info("listening input={} output={} session={} output_hwm={}", input_endpoint_,
               xpub_->endpoint(), session_id_, xpub_->high_water_mark());
  publish_daemon_status(started_ns_, "started");

  const OutputSink::SubscribeHandler subscribed = [this](std::string_view prefix) {
    handle_subscription(prefix);
  };
  // Item 0 is the input, 1 the stream builder; then one per sink that has a socket.
  std::vector<zmq_pollitem_t> items;
  std::vector<OutputSink*> polled;
  items.push_back({input_.handle(), 0, ZMQ_POLLIN, 0});
  // Item 1: the builder's eventfd (a finished build); -1 is ignored by zmq_poll.
  items.push_back({nullptr, builder_.event_fd(), ZMQ_POLLIN, 0});
  for (const auto& sink : sinks_) {
    if (zmq::socket_t* socket = sink->poll_socket();
        socket != nullptr && polled.size() < max_sinks) {
      items.push_back({socket->handle(), 0, ZMQ_POLLIN, 0});
      polled.push_back(sink.get());
    }
  }
  bool fatal = false;
  const SteadyClock::time_point input_from = SteadyClock::now() + subscriber_join_window;
  items[0].events = 0;  // the input queues in its socket until input_from
  while (!stop_requested_.load()) {
    io.poll();
    if (stop_requested_.load()) break;
    auto wait = max_poll_wait;
    const SteadyClock::time_point now = SteadyClock::now();
    if (items[0].events == 0) {
      if (now >= input_from) {
        items[0].events = ZMQ_POLLIN;
      } else {
        wait = std::min(wait, std::chrono::duration_cast<std::chrono::milliseconds>(
                                  input_from - now + std::chrono::microseconds(999)));
      }
    }
    for (const auto& timer : timers) {
      const auto until = std::chrono::duration_cast<std::chrono::milliseconds>(
          timer->expiry() - now + std::chrono::microseconds(999));
      wait = std::clamp(until, std::chrono::milliseconds(0), wait);
    }
    try {
      zmq::poll(items.data(), items.size(), wait);
      for (std::size_t i = 0; i < polled.size(); ++i) {
        if ((items[i + 2].revents & ZMQ_POLLIN) != 0) polled[i]->on_readable(subscribed);
      }
      if ((items[1].revents & ZMQ_POLLIN) != 0 || (items[1].fd < 0 && !openings_.empty())) {
        collect_built();
      }
      if ((items[0].revents & ZMQ_POLLIN) != 0) (void)receive_input(max_messages_per_wakeup, true);
    } catch (const zmq::error_t& error) {
      if (error.num() == EINTR) continue;
      spdlog::critical("socket error: {}", error.what());
      fatal = true;
      break;
    }
  }
  shutdown(fatal);
  return fatal ? 1 : 0;
}

int Daemon::receive_input(int max_messages, bool until_stop) {
  zmq::message_t message;
  int received = 0;
  const SteadyClock::time_point until = SteadyClock::now() + max_work_per_wakeup;
  for (; received < max_messages && !(until_stop && stop_requested_.load()); ++received) {
    if (received > 0 && SteadyClock::now() >= until) break;
    if (!input_.recv(message, zmq::recv_flags::dontwait)) {
      counters_.input_queue_depth = 0;
      break;
    }
    counters_.input_queue_max_depth =
        std::max(counters_.input_queue_max_depth, ++counters_.input_queue_depth);
    if (message.more()) {  // the protocol is single-part: drop every part, count once
      while (message.more() && input_.recv(message, zmq::recv_flags::none)) {
      }
      ++counters_.messages_in;
      counters_.malformed.add("multipart");
      continue;
    }
    handle_input(message);
  }
  return received;
}

void Daemon::drain_input() {
  // Every fit gives up now: none holds up the frames below, the final flush or the exit.
  fits_.cancel_all();
  const SteadyClock::time_point deadline = SteadyClock::now() + shutdown_drain_wait;
  std::uint64_t processed = 0;
  try {
    while (SteadyClock::now() < deadline) {
      if (!openings_.empty()) collect_built();
      zmq_pollitem_t item{input_.handle(), 0, ZMQ_POLLIN, 0};
      if (zmq::poll(&item, 1, shutdown_quiet) == 0) {
        if (openings_.empty()) break;
        continue;  // a build may still hand over its queued input
      }
      processed += static_cast<std::uint64_t>(receive_input(max_messages_per_wakeup, false));
    }
    // Counted, not processed: a producer still sending must not hold up the exit either.
    std::uint64_t left = 0;
    zmq::message_t message;
    const SteadyClock::time_point count_deadline = SteadyClock::now() + shutdown_quiet;
    while (SteadyClock::now() < count_deadline && input_.recv(message, zmq::recv_flags::dontwait)) {
      if (!message.more()) ++left;
    }
    if (left > 0) {
      counters_.rejected.add("shutdown", left);
      spdlog::warn("stopped with {} input messages not processed ({} processed at shutdown)", left,
                   processed);
    } else if (processed > 0) {
      spdlog::info("processed the {} input messages queued at shutdown", processed);
    }
  } catch (const zmq::error_t& error) {
    spdlog::error("socket error while draining the input at shutdown: {}", error.what());
  }
}

void Daemon::shutdown(bool fatal) {
  if (!fatal) drain_input();
  fits_.cancel_all();
  // Streams still being built: what they queued is processed if the build ends in time.
  const SteadyClock::time_point build_deadline = SteadyClock::now() + shutdown_build_wait;
  while (!openings_.empty() && SteadyClock::now() < build_deadline) {
    collect_built();
    if (!openings_.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  for (const auto& [name, opening] : openings_) {
    spdlog::warn("stopped while stream {} was being built: {} queued messages not processed", name,
                 opening.queue.size());
  }
  const std::int64_t now_ns = wall_time_ns();
  for (auto& [name, processor] : streams_) {
    processor->flush();
    processor->publish_status(now_ns);
  }
  frame_notices_.flush(steady_time_ns(), now_ns);
  publish_daemon_status(now_ns, "stopped");
  log_status();
  spdlog::info("stopped");
  curve_.stop();
  input_.close();
  for (auto& sink : sinks_) sink->close();  // the XPUB lingers ≤ 300 ms for the last frames
  context_.close();
}

int daemon_main(int argc, const char* const* argv) {
  CommandLine command_line = parse_command_line(argc, argv);
  if (command_line.exit_code) {
    std::FILE* out = *command_line.exit_code == 0 ? stdout : stderr;
    std::fprintf(out, "%s\n", command_line.message.c_str());
    return *command_line.exit_code;
  }
  auto logger = spdlog::stderr_color_mt("markerfilld");
  logger->set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ %v");
  logger->set_level(spdlog::level::from_str(command_line.config.log_level));
  logger->flush_on(spdlog::level::trace);
  spdlog::set_default_logger(logger);

  if (!command_line.config.redis_url.empty()) return redis_worker_main(command_line.config);
  Daemon daemon(command_line.config);
  if (const auto error = daemon.bind(); !error) {
    std::fprintf(stderr, "markerfilld: %s\n", error.error().message.c_str());
    return 1;
  }
  return daemon.run();
}

}  // namespace markerfill::server
