#include "stream_support.hpp"

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <variant>

#include "markerfill/keys/curve_keys.hpp"
#include "markerfill/protocol/header.hpp"

namespace markerfill::clients {

namespace {

// Lock-free, so safe to store from a signal handler.
std::atomic<bool> interrupt_flag{false};
static_assert(std::atomic<bool>::is_always_lock_free);

extern "C" void on_interrupt(int /*signal*/) {
  interrupt_flag.store(true);
}

}  // namespace

void install_interrupt_handlers() {
  struct sigaction action = {};
  action.sa_handler = on_interrupt;
  sigemptyset(&action.sa_mask);
  action.sa_flags = 0;
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

bool interrupted() {
  return interrupt_flag.load();
}

std::int64_t unix_time_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::string stream_name_from_path(const std::filesystem::path& path) {
  std::string name = path.stem().string();
  for (char& c : name) {
    const bool allowed = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') ||
                         (c >= '0' && c <= '9') || c == '_' || c == '.' || c == '-';
    if (!allowed) c = '_';
  }
  if (name.size() > 64) name.resize(64);
  return name.empty() ? std::string("stream") : name;
}

ReceiveOutcome receive_published(zmq::socket_t& socket,
                                 std::optional<std::chrono::steady_clock::time_point> deadline,
                                 PublishedMessage& out) {
  zmq::message_t part;
  while (true) {
    if (interrupted()) return ReceiveOutcome::interrupted;
    // Checked before every receive, not only after an empty slice: a steady trickle of
    // messages must not hold the deadline off.
    if (deadline && std::chrono::steady_clock::now() >= *deadline) {
      return ReceiveOutcome::timed_out;
    }
    zmq::recv_result_t received;
    try {
      received = socket.recv(part, zmq::recv_flags::none);
    } catch (const zmq::error_t& e) {
      if (e.num() == EINTR) continue;
      throw;
    }
    if (received) break;
    if (deadline && std::chrono::steady_clock::now() >= *deadline) {
      return ReceiveOutcome::timed_out;
    }
  }
  // The remaining parts of a multi-part message arrive atomically with the first.
  std::size_t parts = 1;
  out.topic.assign(static_cast<const char*>(part.data()), part.size());
  out.payload.clear();
  while (part.more()) {
    zmq::recv_result_t received;
    try {
      received = socket.recv(part, zmq::recv_flags::none);
    } catch (const zmq::error_t& e) {
      if (e.num() == EINTR) continue;
      throw;
    }
    if (!received) continue;
    ++parts;
    if (parts == 2) {
      const auto* bytes = static_cast<const std::byte*>(part.data());
      out.payload.assign(bytes, bytes + part.size());
    }
  }
  return parts == 2 ? ReceiveOutcome::message : ReceiveOutcome::malformed;
}

StatusTicker::StatusTicker(double period_s)
    : period_(std::chrono::duration_cast<std::chrono::steady_clock::duration>(
          std::chrono::duration<double>(std::max(period_s, 0.0)))),
      next_(std::chrono::steady_clock::now() + period_) {}

bool StatusTicker::due(std::chrono::steady_clock::time_point now) {
  if (period_ <= std::chrono::steady_clock::duration::zero() || now < next_) return false;
  while (next_ <= now) next_ += period_;
  return true;
}

CLI::Validator stream_name_check() {
  return CLI::Validator(
      [](std::string& name) -> std::string {
        return protocol::is_valid_stream_name(name)
                   ? std::string()
                   : "stream name '" + name + "' is not 1..64 characters of [A-Za-z0-9_.-]";
      },
      "STREAM", "stream name");
}

void add_curve_options(CLI::App& command, CurveClientArgs& args) {
  command.add_option("--curve-server", args.server_public_file,
                     "CURVE: the daemon's public key file (NAME.pub from markerfill keygen)");
  command.add_option("--curve-key", args.secret_key_file,
                     "CURVE: our secret key file (NAME.key from markerfill keygen)");
}

Expected<void, Error> apply_curve_client(zmq::socket_t& socket, const CurveClientArgs& args) {
  if (args.server_public_file.empty() && args.secret_key_file.empty()) return {};
  if (args.server_public_file.empty() || args.secret_key_file.empty()) {
    return Error{"--curve-server and --curve-key go together"};
  }
  if (!keys::curve_available()) return Error{"this libzmq was built without CURVE"};
  const auto server_key = keys::read_key_file(args.server_public_file);
  if (!server_key) return server_key.error();
  const auto secret = keys::read_secret_key_file(args.secret_key_file);
  if (!secret) return secret.error();
  const auto public_key = keys::public_key_of(*secret);
  if (!public_key) {
    return Error{args.secret_key_file + ": " + public_key.error().message};
  }
  try {
    socket.set(zmq::sockopt::curve_serverkey, *server_key);
    socket.set(zmq::sockopt::curve_publickey, *public_key);
    socket.set(zmq::sockopt::curve_secretkey, *secret);
  } catch (const zmq::error_t& e) {
    return Error{std::string("cannot set CURVE keys: ") + e.what()};
  }
  return {};
}

Expected<zmq::socket_t, Error> open_subscriber(zmq::context_t& context, const std::string& endpoint,
                                               const CurveClientArgs& curve,
                                               const std::vector<std::string>& subscriptions,
                                               SubscriberQueue queue, const std::string& action) {
  try {
    zmq::socket_t socket(context, zmq::socket_type::sub);
    // A subscriber started before the daemon listens retries its connection; at ZeroMQ's
    // default 100 ms a producer sending at full speed can be done before it is connected.
    socket.set(zmq::sockopt::reconnect_ivl, subscriber_reconnect_ms);
    socket.set(zmq::sockopt::rcvtimeo, receive_slice_ms);
    socket.set(zmq::sockopt::linger, 0);
    if (queue == SubscriberQueue::unbounded) socket.set(zmq::sockopt::rcvhwm, 0);
    if (const auto error = apply_curve_client(socket, curve); !error) return error.error();
    socket.connect(endpoint);
    for (const std::string& prefix : subscriptions) socket.set(zmq::sockopt::subscribe, prefix);
    return socket;
  } catch (const zmq::error_t& e) {
    return Error{"cannot " + action + " '" + endpoint + "': " + e.what()};
  }
}

Expected<zmq::socket_t, Error> open_pusher(zmq::context_t& context, const std::string& endpoint,
                                           const CurveClientArgs& curve, int send_hwm,
                                           int linger_ms, int send_timeout_ms) {
  try {
    zmq::socket_t socket(context, zmq::socket_type::push);
    socket.set(zmq::sockopt::sndhwm, send_hwm);
    socket.set(zmq::sockopt::immediate, 1);
    socket.set(zmq::sockopt::sndtimeo, send_timeout_ms);
    socket.set(zmq::sockopt::linger, linger_ms);
    if (const auto error = apply_curve_client(socket, curve); !error) return error.error();
    socket.connect(endpoint);
    return socket;
  } catch (const zmq::error_t& e) {
    return Error{"cannot connect to '" + endpoint + "': " + e.what()};
  }
}

std::string curve_silence_hint(const CurveClientArgs& args) {
  if (args.server_public_file.empty()) return "";
  return " (with CURVE this may be authentication: check that " + args.server_public_file +
         " is the daemon's public key and that ours is in its allowed keys)";
}

std::uint64_t SequenceTracker::observe(std::uint64_t session_id, std::uint64_t sequence,
                                       std::optional<std::int64_t> source_frame) {
  std::uint64_t skipped = 0;
  if (session_ && *session_ != session_id) {
    SessionChange change;
    change.from_session = *session_;
    change.to_session = session_id;
    change.first_sequence = sequence;
    change.last_source_frame = last_source_frame_;
    change.first_source_frame = source_frame;
    change.lost = sequence;
    // A source frame number that went back (a looping producer) says nothing about the gap.
    if (last_source_frame_ && source_frame && *source_frame > *last_source_frame_ + 1) {
      change.lost = std::max(change.lost,
                             static_cast<std::uint64_t>(*source_frame - *last_source_frame_ - 1));
    }
    skipped = change.lost;
    session_changes_.push_back(change);
    next_.reset();
  }
  session_ = session_id;
  if (next_ && sequence > *next_) skipped = sequence - *next_;
  lost_ += skipped;
  next_ = sequence + 1;
  last_source_frame_ = source_frame;
  return skipped;
}

std::uint64_t SequenceTracker::missing_through(std::uint64_t last_sequence) {
  if (!next_ || last_sequence < *next_) return 0;
  const std::uint64_t missing = last_sequence + 1 - *next_;
  lost_ += missing;
  next_ = last_sequence + 1;
  return missing;
}

std::string describe_session_changes(const std::vector<SessionChange>& changes) {
  if (changes.empty()) return "";
  std::string text = "daemon session changed " + std::to_string(changes.size()) +
                     (changes.size() == 1 ? " time (" : " times (");
  for (std::size_t i = 0; i < changes.size(); ++i) {
    const SessionChange& c = changes[i];
    char line[200];
    std::snprintf(line, sizeof line, "%s%016llx -> %016llx at sequence %llu", i == 0 ? "" : "; ",
                  static_cast<unsigned long long>(c.from_session),
                  static_cast<unsigned long long>(c.to_session),
                  static_cast<unsigned long long>(c.first_sequence));
    text += line;
    if (c.last_source_frame && c.first_source_frame) {
      text += ", source frame " + std::to_string(*c.last_source_frame) + " -> " +
              std::to_string(*c.first_source_frame);
    }
    text += ", " + std::to_string(c.lost) + " frames lost";
  }
  return text + ")";
}

std::string describe_latency(const protocol::LatencyHistogram& latency) {
  if (latency.count() == 0) return "no samples";
  char text[160];
  auto ms = [](std::int64_t ns) { return static_cast<double>(ns) / 1e6; };
  std::snprintf(text, sizeof text, "p50 %.3f ms, p99 %.3f ms, p99.9 %.3f ms, max %.3f ms (%llu)",
                ms(latency.quantile_ns(0.5)), ms(latency.quantile_ns(0.99)),
                ms(latency.quantile_ns(0.999)), ms(latency.max_ns()),
                static_cast<unsigned long long>(latency.count()));
  return text;
}

}  // namespace markerfill::clients
