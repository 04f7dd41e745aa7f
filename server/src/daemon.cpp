#include "markerfill/server/daemon.hpp"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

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
#include <future>
#include <random>

#include "markerfill/protocol/control.hpp"
#include "markerfill/protocol/end_of_stream.hpp"
#include "markerfill/protocol/header.hpp"
#include "markerfill/protocol/metadata.hpp"
#include "markerfill/protocol/status.hpp"
#include "markerfill/protocol/topic.hpp"
#include "markerfill/server/clock.hpp"

namespace markerfill::server {
namespace {

using SteadyClock = std::chrono::steady_clock;

std::uint64_t make_session_id() {
  std::random_device device;
  std::uint64_t id = 0;
  while (id == 0) id = (std::uint64_t{device()} << 32) ^ std::uint64_t{device()};
  return id;
}

// Refits run on their own thread; the filler only waits if one is not done by its swap frame.
engine::RefitLauncher async_launcher() {
  return [](std::function<std::optional<engine::SubspaceModel>()> fit) {
    try {
      return std::async(std::launch::async, std::move(fit));
    } catch (const std::system_error&) {
      // No thread available: the filler runs the fit inline when it needs the result.
      return std::async(std::launch::deferred, std::move(fit));
    }
  };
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

constexpr std::chrono::milliseconds max_poll_wait{50};
constexpr int max_messages_per_wakeup = 256;  // bounds the time between timer checks

}  // namespace

Daemon::Daemon(Config config)
    : config_(std::move(config)),
      session_id_(make_session_id()),
      context_(1),
      input_(context_, zmq::socket_type::pull),
      output_(context_, zmq::socket_type::xpub),
      admission_(config_) {
  spdlog::set_level(spdlog::level::from_str(config_.log_level));
}

Daemon::~Daemon() {
  streams_.clear();  // waits for refits still running
}

std::optional<std::string> Daemon::bind() {
  try {
    // The decoder counts messages above max_message_bytes as too_large; ZeroMQ itself drops
    // (and disconnects) anything above twice that, so nothing larger is ever buffered.
    input_.set(zmq::sockopt::maxmsgsize, static_cast<std::int64_t>(2 * config_.max_message_bytes));
    input_.set(zmq::sockopt::rcvhwm, config_.input_hwm);
    input_.set(zmq::sockopt::linger, 0);
    output_.set(zmq::sockopt::sndhwm, config_.output_hwm);
    output_.set(zmq::sockopt::xpub_nodrop, true);  // full pipes make send fail: counted drops
    output_.set(zmq::sockopt::xpub_verbose, true); // every subscribe, for late-joiner metadata
    output_.set(zmq::sockopt::linger, 300);        // final frames still leave; exit < 1 s
  } catch (const zmq::error_t& error) {
    return std::string("cannot configure sockets: ") + error.what();
  }
  if (std::optional<std::string> error = curve_.configure(config_, context_, input_, output_)) {
    return error;
  }
  try {
    input_.bind(config_.input_endpoint);
  } catch (const zmq::error_t& error) {
    return "cannot bind input " + config_.input_endpoint + ": " + error.what();
  }
  try {
    output_.bind(config_.output_endpoint);
  } catch (const zmq::error_t& error) {
    return "cannot bind output " + config_.output_endpoint + ": " + error.what();
  }
  input_endpoint_ = input_.get(zmq::sockopt::last_endpoint);
  output_endpoint_ = output_.get(zmq::sockopt::last_endpoint);
  return std::nullopt;
}

bool Daemon::publish(std::string_view topic, std::span<const std::byte> payload) {
  try {
    if (!output_.send(zmq::const_buffer(topic.data(), topic.size()),
                      zmq::send_flags::sndmore | zmq::send_flags::dontwait)) {
      ++counters_.dropped;
      return false;
    }
    // The high-water mark counts whole messages, so the second part always fits.
    if (!output_.send(zmq::const_buffer(payload.data(), payload.size()),
                      zmq::send_flags::dontwait)) {
      (void)output_.send(zmq::const_buffer(payload.data(), payload.size()),
                         zmq::send_flags::none);
    }
  } catch (const zmq::error_t& error) {
    ++counters_.dropped;
    spdlog::error("publish on {} failed: {}", topic, error.what());
    return false;
  }
  ++counters_.published;
  return true;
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
  if (log_limiter_.allow("malformed " + reason, wall_time_ns(), suppressed)) {
    spdlog::warn("malformed input message: {}{}{} ({} more suppressed)", reason,
                 stream.empty() ? "" : " on stream ", stream, suppressed);
  }
}

void Daemon::count_rejected(const std::string& reason, std::string_view stream) {
  counters_.rejected.add(reason);
  std::uint64_t suppressed = 0;
  if (log_limiter_.allow("rejected " + reason, wall_time_ns(), suppressed)) {
    spdlog::warn("rejected input message: {} on stream '{}' ({} more suppressed)", reason, stream,
                 suppressed);
  }
}

void Daemon::handle_input(const zmq::message_t& message, std::int64_t receive_time_ns) {
  ++counters_.messages_in;
  const std::span<const std::byte> bytes = bytes_of(message);
  protocol::DecodeOptions options;
  options.max_message_bytes = config_.max_message_bytes;
  const protocol::DecodeResult<protocol::MessageHeader> header =
      protocol::peek_header(bytes, options);
  if (!header) {
    count_malformed(header.error(), "");
    return;
  }
  const std::string_view stream = header->stream;
  switch (header->type) {
    case protocol::MessageType::frame: {
      StreamProcessor* processor = find_stream(stream);
      if (processor == nullptr) {
        count_rejected("unknown_stream", stream);
        return;
      }
      if (!admission_.may_feed(stream, message_owner(message))) {
        count_rejected("not_stream_owner", stream);
        return;
      }
      admission_.touch(stream, receive_time_ns);
      const protocol::DecodeStatus status =
          protocol::decode_frame_into(bytes, input_frame_, options);
      if (!status) {
        count_malformed(status.error(), stream);
        return;
      }
      processor->on_frame(input_frame_, receive_time_ns);
      return;
    }
    case protocol::MessageType::metadata: {
      protocol::DecodeResult<protocol::MetadataMessage> metadata =
          protocol::decode_metadata(bytes, options);
      if (!metadata) {
        count_malformed(metadata.error(), stream);
        return;
      }
      // Rejections of a stream's metadata are also told to its <stream>/status subscribers.
      const auto reject_stream = [&](const std::string& reason) {
        count_rejected(reason, stream);
        publish_rejection_notice(*this, session_id_, stream, reason, receive_time_ns);
      };
      if (static_cast<std::int64_t>(metadata->marker_names.size()) > config_.max_markers) {
        reject_stream("too_many_markers");
        return;
      }
      if (metadata->rate_hz > config_.max_rate_hz) {
        reject_stream("rate_too_high");
        return;
      }
      StreamProcessor* processor = find_stream(stream);
      if (processor == nullptr &&
          static_cast<std::int64_t>(streams_.size()) >= config_.max_streams) {
        reject_stream("too_many_streams");
        return;
      }
      if (std::optional<std::string> reason = admission_.admit_metadata(
              stream, message_owner(message), metadata->marker_names.size(), metadata->rate_hz,
              bytes.size(), receive_time_ns)) {
        reject_stream(*reason);
        return;
      }
      if (processor == nullptr) {
        auto created = std::make_unique<StreamProcessor>(std::string(stream), session_id_, config_,
                                                         *this, async_launcher());
        processor = created.get();
        streams_.emplace(std::string(stream), std::move(created));
        spdlog::info("new stream {}: {} markers at {} Hz", stream,
                     metadata->marker_names.size(), metadata->rate_hz);
      }
      processor->on_metadata(*metadata);
      return;
    }
    case protocol::MessageType::end_of_stream: {
      const protocol::DecodeResult<protocol::EndOfStreamMessage> eos =
          protocol::decode_end_of_stream(bytes, options);
      if (!eos) {
        count_malformed(eos.error(), stream);
        return;
      }
      StreamProcessor* processor = find_stream(stream);
      if (processor == nullptr) {
        count_rejected("unknown_stream", stream);
        return;
      }
      if (!admission_.may_feed(stream, message_owner(message))) {
        count_rejected("not_stream_owner", stream);
        return;
      }
      processor->on_end_of_stream(*eos);
      spdlog::info("end of stream {}: {}", stream, processor->status(wall_time_ns()).message);
      admission_.release(stream);  // the slot is free; a new stream needs new metadata
      streams_.erase(streams_.find(stream));
      return;
    }
    case protocol::MessageType::control:
      handle_control(stream, message);
      return;
    case protocol::MessageType::status:
      count_rejected("unexpected_status", stream);
      return;
  }
}

void Daemon::handle_control(std::string_view stream, const zmq::message_t& message) {
  protocol::DecodeOptions options;
  options.max_message_bytes = config_.max_message_bytes;
  const protocol::DecodeResult<protocol::ControlMessage> control =
      protocol::decode_control(bytes_of(message), options);
  if (!control) {
    count_malformed(control.error(), stream);
    return;
  }
  ++counters_.controls;
  const std::int64_t now_ns = wall_time_ns();
  if (stream.empty()) {
    for (auto& [name, processor] : streams_) {
      if (control->request == protocol::ControlRequest::metadata) {
        processor->publish_metadata();
      } else {
        processor->publish_status(now_ns);
      }
    }
    if (control->request == protocol::ControlRequest::status) publish_daemon_status(now_ns, "");
    return;
  }
  StreamProcessor* processor = find_stream(stream);
  if (processor == nullptr) {
    count_rejected("unknown_stream", stream);
    return;
  }
  if (control->request == protocol::ControlRequest::metadata) {
    processor->publish_metadata();
  } else {
    processor->publish_status(now_ns);
  }
}

void Daemon::handle_subscription(const zmq::message_t& message) {
  const auto* data = static_cast<const char*>(message.data());
  if (message.size() < 1 || data[0] != 1) return;  // 0 = unsubscribe
  ++counters_.subscriptions;
  const std::string_view prefix(data + 1, message.size() - 1);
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
  nlohmann::json names = nlohmann::json::array();
  for (const auto& [name, processor] : streams_) names.push_back(name);
  status.details = {
      {"uptime_ns", now_ns - started_ns_},
      {"input_endpoint", input_endpoint_},
      {"output_endpoint", output_endpoint_},
      {"streams", names},
      {"messages_in", counters_.messages_in},
      {"controls", counters_.controls},
      {"subscriptions", counters_.subscriptions},
      {"published", counters_.published},
      {"dropped", counters_.dropped},
      {"malformed", counters_.malformed.to_json()},
      {"rejected", counters_.rejected.to_json()},
      {"auth", curve_.to_json()},
      {"admission", admission_.to_json()},
  };
  if (protocol::encode(status, buffer_).ok()) {
    (void)publish(protocol::daemon_status_topic, buffer_);
  }
}

void Daemon::log_status() const {
  spdlog::info("status: {} streams, {} messages in, {} malformed, {} rejected, {} published, {} "
               "dropped",
               streams_.size(), counters_.messages_in, counters_.malformed.total(),
               counters_.rejected.total(), counters_.published, counters_.dropped);
  for (const auto& [name, processor] : streams_) {
    const StreamCounters& c = processor->counters();
    spdlog::info("stream {}: {}; malformed {}, rejected frames {} samples {}, dropped {}, live "
                 "latency p50 {} ns p99 {} ns",
                 name, processor->status(wall_time_ns()).message, c.malformed.total(),
                 c.rejected_frames.total(), c.rejected_samples.total(),
                 c.live_dropped + c.smoothed_dropped + c.other_dropped,
                 processor->live_latency().quantile_ns(0.5),
                 processor->live_latency().quantile_ns(0.99));
  }
}

int Daemon::run() {
  started_ns_ = wall_time_ns();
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
        publish_daemon_status(now_ns, "");
        log_status();
      }));
  timers.push_back(std::make_unique<PeriodicTimer>(
      io, std::chrono::milliseconds(config_.metadata_interval_ms), [this] {
        for (auto& [name, processor] : streams_) processor->publish_metadata();
      }));
  const std::int64_t tick_ms = std::clamp<std::int64_t>(config_.idle_timeout_ms / 4, 1, 100);
  timers.push_back(
      std::make_unique<PeriodicTimer>(io, std::chrono::milliseconds(tick_ms), [this] {
        const std::int64_t now_ns = wall_time_ns();
        for (auto& [name, processor] : streams_) processor->on_tick(now_ns);
        for (const std::string& name : admission_.idle_streams(now_ns)) {
          spdlog::info("stream {} idle for {} ms: released", name, config_.stream_release_ms);
          if (const auto it = streams_.find(name); it != streams_.end()) {
            it->second->flush();
            it->second->publish_status(now_ns);
            streams_.erase(it);
          }
          admission_.release(name);
        }
      }));
  for (auto& timer : timers) timer->start();

  spdlog::info("listening input={} output={} session={}", input_endpoint_, output_endpoint_,
               session_id_);
  publish_daemon_status(started_ns_, "started");

  zmq::message_t message;
  bool fatal = false;
  while (!stop_requested_.load()) {
    io.poll();
    if (stop_requested_.load()) break;
    auto wait = max_poll_wait;
    const SteadyClock::time_point now = SteadyClock::now();
    for (const auto& timer : timers) {
      const auto until = std::chrono::duration_cast<std::chrono::milliseconds>(
          timer->expiry() - now + std::chrono::microseconds(999));
      wait = std::clamp(until, std::chrono::milliseconds(0), wait);
    }
    zmq_pollitem_t items[] = {{input_.handle(), 0, ZMQ_POLLIN, 0},
                              {output_.handle(), 0, ZMQ_POLLIN, 0}};
    try {
      zmq::poll(items, 2, wait);
      if ((items[1].revents & ZMQ_POLLIN) != 0) {
        for (int i = 0; i < max_messages_per_wakeup; ++i) {
          if (!output_.recv(message, zmq::recv_flags::dontwait)) break;
          handle_subscription(message);
        }
      }
      if ((items[0].revents & ZMQ_POLLIN) != 0) {
        for (int i = 0; i < max_messages_per_wakeup && !stop_requested_.load(); ++i) {
          if (!input_.recv(message, zmq::recv_flags::dontwait)) break;
          if (message.more()) {  // the protocol is single-part: drop every part, count once
            while (message.more() && input_.recv(message, zmq::recv_flags::none)) {
            }
            ++counters_.messages_in;
            counters_.malformed.add("multipart");
            continue;
          }
          try {
            handle_input(message, wall_time_ns());
          } catch (const std::exception& error) {
            counters_.rejected.add("internal_error");
            std::uint64_t suppressed = 0;
            if (log_limiter_.allow("internal_error", wall_time_ns(), suppressed)) {
              spdlog::error("internal error handling an input message: {} ({} more suppressed)",
                            error.what(), suppressed);
            }
          }
        }
      }
    } catch (const zmq::error_t& error) {
      if (error.num() == EINTR) continue;
      spdlog::critical("socket error: {}", error.what());
      fatal = true;
      break;
    }
  }
  shutdown();
  return fatal ? 1 : 0;
}

void Daemon::shutdown() {
  const std::int64_t now_ns = wall_time_ns();
  for (auto& [name, processor] : streams_) {
    processor->flush();
    processor->publish_status(now_ns);
  }
  publish_daemon_status(now_ns, "stopped");
  log_status();
  spdlog::info("stopped");
  curve_.stop();
  input_.close();
  output_.close();  // lingers up to 300 ms for subscribers to take the last frames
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

  Daemon daemon(command_line.config);
  if (const std::optional<std::string> error = daemon.bind()) {
    std::fprintf(stderr, "markerfilld: %s\n", error->c_str());
    return 1;
  }
  return daemon.run();
}

}  // namespace markerfill::server
