#include "qtm_server.hpp"

#include <array>
#include <boost/asio/dispatch.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/write.hpp>
#include <cmath>
#include <cstring>
#include <deque>
#include <optional>

#include "tcp_listen.hpp"

namespace markerfill::clients {

namespace asio = boost::asio;
using tcp = asio::ip::tcp;
namespace qtm = bridges::qtm;

namespace {

using Bytes = std::shared_ptr<const std::vector<std::byte>>;

// Client packets are commands: anything larger is not a QTM client.
constexpr std::uint32_t max_client_packet_bytes = 64 * 1024;
// Replies that may pile up unread (beyond the frame queue) before the client counts as stalled.
constexpr std::size_t max_queued_replies = 256;

Bytes text_packet(qtm::PacketType type, std::string_view text) {
  auto out = std::make_shared<std::vector<std::byte>>();
  qtm::encode_text_packet(type, text, *out);
  return out;
}

Bytes event_packet(qtm::Event event) {
  auto out = std::make_shared<std::vector<std::byte>>();
  qtm::encode_event(event, *out);
  return out;
}

}  // namespace

struct QtmServer::State {
  std::vector<std::shared_ptr<Session>> sessions;
  qtm::Parameters parameters;
  bool have_parameters = false;
  qtm::Event state = qtm::Event::connected;
  std::shared_ptr<const QtmFrame> latest;
  bool shutting_down = false;
  std::unique_ptr<asio::steady_timer> shutdown_timer;

  void remove(const Session* session) {
    std::erase_if(sessions, [&](const std::shared_ptr<Session>& s) { return s.get() == session; });
    if (shutting_down && sessions.empty() && shutdown_timer) shutdown_timer->cancel();
  }
};

class QtmServer::Session : public std::enable_shared_from_this<Session> {
 public:
  Session(QtmServer& server, tcp::socket socket)
      : server_(server), socket_(std::move(socket)), in_(max_client_packet_bytes) {}

  void start() {
    boost::system::error_code ignored;
    socket_.set_option(tcp::no_delay(true), ignored);
    send(text_packet(qtm::PacketType::command, "QTM RT Interface connected"), false);
    read_next();
  }

  void send(Bytes packet, bool is_data) {
    if (closed_ || closing_) return;
    if (is_data) {
      if (data_queued_ >= server_.options_.queue_frames) {
        server_.counters_.frames_dropped.fetch_add(1, std::memory_order_relaxed);
        return;
      }
      ++data_queued_;
      server_.counters_.frames_sent.fetch_add(1, std::memory_order_relaxed);
    } else if (out_.size() - data_queued_ >= max_queued_replies) {
      server_.counters_.clients_stalled.fetch_add(1, std::memory_order_relaxed);
      close_now();
      return;
    }
    out_.push_back({std::move(packet), is_data});
    if (!writing_) write_next();
  }

  // The packet for this frame and these components, encoded once per frame for all clients.
  void on_frame(const QtmFrame& frame, std::array<Bytes, 8>& encoded) {
    if (!streaming_ || closed_ || closing_) return;
    if (counter_++ % divisor_ != 0) return;
    Bytes& packet = encoded[components_ & 7U];
    if (!packet) packet = encode(frame, components_);
    send(packet, true);
  }

  void close_after_flush() {
    if (closed_) return;
    closing_ = true;
    if (!writing_) close_now();
  }

  void close_now() {
    if (closed_) return;
    closed_ = true;
    boost::system::error_code ignored;
    socket_.shutdown(tcp::socket::shutdown_both, ignored);
    socket_.close(ignored);
    server_.counters_.clients_now.fetch_sub(1, std::memory_order_relaxed);
    server_.state_->remove(this);
  }

  static Bytes encode(const QtmFrame& frame, std::uint8_t components) {
    auto out = std::make_shared<std::vector<std::byte>>();
    qtm::DataFrame data;
    data.timestamp_us = frame.timestamp_us;
    data.frame_number = frame.frame_number;
    data.xyz_mm = frame.xyz_mm;
    data.residual_mm = frame.residual_mm;
    qtm::encode_data(data, components, *out);
    return out;
  }

 private:
  struct Queued {
    Bytes bytes;
    bool is_data = false;
  };

  void read_next() {
    socket_.async_read_some(
        asio::buffer(in_.data() + in_used_, in_.size() - in_used_),
        [self = shared_from_this()](const boost::system::error_code& error, std::size_t n) {
          if (self->closed_) return;
          if (error) {
            self->close_now();
            return;
          }
          self->in_used_ += n;
          self->consume();
          if (!self->closed_ && !self->closing_) self->read_next();
        });
  }

  void consume() {
    std::size_t at = 0;
    while (!closed_ && !closing_) {
      const std::span<const std::byte> rest(in_.data() + at, in_used_ - at);
      const qtm::Result<std::optional<qtm::Packet>> next =
          qtm::next_packet(rest, max_client_packet_bytes);
      if (!next) {
        server_.counters_.malformed.fetch_add(1, std::memory_order_relaxed);
        send(text_packet(qtm::PacketType::error,
                         std::string("Malformed packet: ") + qtm::to_string(next.error())),
             false);
        close_after_flush();
        return;
      }
      if (!next->has_value()) break;
      const qtm::Packet& packet = **next;
      at += packet.size_bytes;
      handle(packet);
    }
    if (at > 0) {
      std::memmove(in_.data(), in_.data() + at, in_used_ - at);
      in_used_ -= at;
    }
  }

  void refuse(std::string_view message) {
    server_.counters_.commands_refused.fetch_add(1, std::memory_order_relaxed);
    send(text_packet(qtm::PacketType::error, message), false);
  }

  void reply(std::string_view text) { send(text_packet(qtm::PacketType::command, text), false); }

  void handle(const qtm::Packet& packet) {
    if (packet.type == qtm::PacketType::xml) {
      refuse("Setting parameters is not available: markerfill serves a filled stream");
      return;
    }
    if (packet.type != qtm::PacketType::command) {
      refuse("Expected a command packet");
      return;
    }
    const qtm::Result<std::string> text = qtm::packet_text(packet);
    if (!text) {
      refuse("Parse error");
      return;
    }
    server_.counters_.commands.fetch_add(1, std::memory_order_relaxed);
    const Expected<qtm::Command, std::string> command = qtm::parse_command(*text);
    if (!command) {
      refuse(command.error());
      return;
    }
    State& state = *server_.state_;
    switch (command->kind) {
      case qtm::CommandKind::version:
        if (command->set_minor_version) {
          minor_ = *command->set_minor_version;
          reply("Version set to 1." + std::to_string(minor_));
        } else {
          reply("Version is 1." + std::to_string(minor_));
        }
        return;
      case qtm::CommandKind::qtm_version:
        reply("QTM Version is markerfill 0.1.0");
        return;
      case qtm::CommandKind::byte_order:
        reply("Byte order is little endian");
        return;
      case qtm::CommandKind::get_state:
        send(event_packet(state.state), false);
        return;
      case qtm::CommandKind::get_parameters: {
        const bool general = command->parameters_all || command->parameters_general;
        const bool three_d = command->parameters_all || command->parameters_3d;
        send(text_packet(qtm::PacketType::xml,
                         qtm::parameters_xml(state.parameters, general, three_d, minor_)),
             false);
        return;
      }
      case qtm::CommandKind::get_current_frame:
        if (!state.latest) {
          auto out = std::make_shared<std::vector<std::byte>>();
          qtm::encode_no_more_data(*out);
          send(out, false);
        } else {
          send(encode(*state.latest, command->components), false);
        }
        return;
      case qtm::CommandKind::stream_frames: {
        streaming_ = true;
        components_ = command->components;
        counter_ = 0;
        divisor_ = 1;
        if (command->rate.kind == qtm::StreamRate::Kind::frequency_divisor) {
          divisor_ = command->rate.value;
        } else if (command->rate.kind == qtm::StreamRate::Kind::frequency &&
                   state.parameters.frequency_hz > 0.0) {
          const double ratio =
              state.parameters.frequency_hz / static_cast<double>(command->rate.value);
          divisor_ = static_cast<std::uint32_t>(std::max(1.0, std::round(ratio)));
        }
        return;  // QTM does not answer a StreamFrames that it accepts
      }
      case qtm::CommandKind::stream_frames_stop:
        streaming_ = false;
        return;
      case qtm::CommandKind::quit:
        reply("Bye bye");
        close_after_flush();
        return;
    }
  }

  void write_next() {
    if (out_.empty()) {
      writing_ = false;
      if (closing_) close_now();
      return;
    }
    writing_ = true;
    const Bytes& front = out_.front().bytes;
    asio::async_write(
        socket_, asio::buffer(front->data(), front->size()),
        [self = shared_from_this()](const boost::system::error_code& error, std::size_t) {
          if (self->closed_) return;
          if (error) {
            self->close_now();
            return;
          }
          if (self->out_.front().is_data) --self->data_queued_;
          self->out_.pop_front();
          self->write_next();
        });
  }

  QtmServer& server_;
  tcp::socket socket_;
  std::vector<std::byte> in_;
  std::size_t in_used_ = 0;
  std::deque<Queued> out_;
  bool writing_ = false;
  std::size_t data_queued_ = 0;
  int minor_ = qtm::newest_minor_version;
  bool streaming_ = false;
  std::uint8_t components_ = 0;
  std::uint32_t divisor_ = 1;
  std::uint64_t counter_ = 0;
  bool closing_ = false;
  bool closed_ = false;
};

QtmServer::QtmServer(QtmServerOptions options)
    : options_(std::move(options)), acceptor_(io_), state_(std::make_shared<State>()) {
  state_->parameters.axis_upwards = options_.axis_upwards;
}

QtmServer::~QtmServer() {
  stop();
}

Expected<void, Error> QtmServer::start(const std::string& address, std::uint16_t port) {
  if (Expected<void, Error> listening = listen_tcp(acceptor_, address, port); !listening) {
    return listening.error();
  }
  port_ = acceptor_.local_endpoint().port();
  accept_next();
  thread_ = std::thread([this] { io_.run(); });
  return {};
}

void QtmServer::accept_next() {
  acceptor_.async_accept([this](const boost::system::error_code& error, tcp::socket socket) {
    if (error) {
      if (error == asio::error::operation_aborted || !acceptor_.is_open()) return;
    } else if (state_->sessions.size() >= options_.max_clients) {
      counters_.clients_refused.fetch_add(1, std::memory_order_relaxed);
      std::vector<std::byte> refusal;
      qtm::encode_text_packet(qtm::PacketType::error, "Too many clients", refusal);
      boost::system::error_code ignored;
      asio::write(socket, asio::buffer(refusal), ignored);
      socket.close(ignored);
    } else {
      counters_.clients_accepted.fetch_add(1, std::memory_order_relaxed);
      counters_.clients_now.fetch_add(1, std::memory_order_relaxed);
      auto session = std::make_shared<Session>(*this, std::move(socket));
      state_->sessions.push_back(session);
      session->start();
    }
    accept_next();
  });
}

void QtmServer::publish_parameters(std::vector<std::string> labels, double frequency_hz) {
  asio::dispatch(io_, [this, labels = std::move(labels), frequency_hz]() mutable {
    State& state = *state_;
    const bool changed = !state.have_parameters || state.parameters.labels != labels ||
                         state.parameters.frequency_hz != frequency_hz;
    if (!changed && state.state == qtm::Event::capture_started) return;
    const bool was_running = state.state == qtm::Event::capture_started;
    state.parameters.labels = std::move(labels);
    state.parameters.frequency_hz = frequency_hz;
    state.have_parameters = true;
    state.latest.reset();
    const std::vector<std::shared_ptr<Session>> sessions = state.sessions;
    // Clients re-read the parameters when a capture starts.
    if (was_running) {
      for (const auto& s : sessions) s->send(event_packet(qtm::Event::capture_stopped), false);
    }
    state.state = qtm::Event::capture_started;
    for (const auto& s : sessions) s->send(event_packet(qtm::Event::capture_started), false);
  });
}

void QtmServer::publish_frame(std::shared_ptr<const QtmFrame> frame) {
  asio::dispatch(io_, [this, frame = std::move(frame)] {
    State& state = *state_;
    state.latest = frame;
    std::array<Bytes, 8> encoded{};
    const std::vector<std::shared_ptr<Session>> sessions = state.sessions;
    for (const auto& s : sessions) s->on_frame(*frame, encoded);
  });
}

void QtmServer::publish_end() {
  asio::dispatch(io_, [this] {
    State& state = *state_;
    if (state.state != qtm::Event::capture_started) return;
    state.state = qtm::Event::capture_stopped;
    const std::vector<std::shared_ptr<Session>> sessions = state.sessions;
    for (const auto& s : sessions) s->send(event_packet(qtm::Event::capture_stopped), false);
  });
}

void QtmServer::stop() {
  if (stopped_) return;
  stopped_ = true;
  if (!thread_.joinable()) return;
  asio::post(io_, [this] {
    State& state = *state_;
    boost::system::error_code ignored;
    acceptor_.close(ignored);
    state.shutting_down = true;
    const std::vector<std::shared_ptr<Session>> sessions = state.sessions;
    if (sessions.empty()) return;
    // A client that does not read cannot hold the exit up for more than a second.
    state.shutdown_timer = std::make_unique<asio::steady_timer>(io_, std::chrono::seconds(1));
    state.shutdown_timer->async_wait([this](const boost::system::error_code& error) {
      if (error) return;
      const std::vector<std::shared_ptr<Session>> left = state_->sessions;
      for (const auto& s : left) s->close_now();
    });
    for (const auto& s : sessions) {
      s->send(event_packet(qtm::Event::qtm_shutting_down), false);
      s->close_after_flush();
    }
  });
  thread_.join();
}

}  // namespace markerfill::clients
