#include "markerfill/server/curve_server.hpp"

#include <spdlog/spdlog.h>
#include <zmq.h>

#include <array>
#include <cstring>
#include <variant>
#include <vector>

#include "markerfill/keys/curve_keys.hpp"
#include "markerfill/server/clock.hpp"
#include "markerfill/server/log_limiter.hpp"

namespace markerfill::server {
namespace {

constexpr const char* zap_endpoint = "inproc://zeromq.zap.01";
constexpr const char* input_monitor_endpoint = "inproc://markerfilld.monitor.input";
constexpr const char* output_monitor_endpoint = "inproc://markerfilld.monitor.output";
constexpr int handshake_failure_events =
    ZMQ_EVENT_HANDSHAKE_FAILED_NO_DETAIL | ZMQ_EVENT_HANDSHAKE_FAILED_PROTOCOL;

std::string part_text(const zmq::message_t& part) {
  return {static_cast<const char*>(part.data()), part.size()};
}

}  // namespace

std::string_view message_owner(const zmq::message_t& message) {
  // zmq_msg_gets returns NULL (EINVAL) when the property does not exist.
  if (const char* user = zmq_msg_gets(message.handle(), "User-Id"); user && *user) return user;
  if (const char* address = zmq_msg_gets(message.handle(), "Peer-Address"); address) {
    return address;
  }
  return "";
}

CurveServer::~CurveServer() {
  stop();
}

void CurveServer::stop() {
  stop_.store(true);
  if (thread_.joinable()) thread_.join();
}

Expected<void, Error> CurveServer::configure(const Config& config, zmq::context_t& context,
                                             zmq::socket_t& input, zmq::socket_t& output) {
  if (config.curve_key_file.empty()) return {};
  if (!keys::curve_available())
    return Error{"CURVE requested but this libzmq was built without it"};
  const Expected<std::string, Error> secret = keys::read_secret_key_file(config.curve_key_file);
  if (!secret) return secret.error();
  const Expected<std::vector<std::string>, Error> allowed =
      keys::read_key_list(config.curve_allow_file);
  if (!allowed) return allowed.error();
  for (const std::string& key : *allowed) {
    std::array<std::uint8_t, 32> binary{};
    if (zmq_z85_decode(binary.data(), key.c_str()) == nullptr) return Error{"bad key " + key};
    allowed_keys_.emplace(reinterpret_cast<const char*>(binary.data()), binary.size());
  }
  try {
    zmq::socket_t handler(context, zmq::socket_type::rep);
    handler.set(zmq::sockopt::linger, 0);
    handler.bind(zap_endpoint);
    for (zmq::socket_t* socket : {&input, &output}) {
      socket->set(zmq::sockopt::curve_server, true);
      socket->set(zmq::sockopt::curve_secretkey, *secret);
      socket->set(zmq::sockopt::zap_domain, "markerfilld");
    }
    if (zmq_socket_monitor(input.handle(), input_monitor_endpoint, handshake_failure_events) != 0 ||
        zmq_socket_monitor(output.handle(), output_monitor_endpoint, handshake_failure_events) !=
            0) {
      return Error{std::string("cannot monitor sockets: ") + zmq_strerror(zmq_errno())};
    }
    zmq::socket_t input_monitor(context, zmq::socket_type::pair);
    zmq::socket_t output_monitor(context, zmq::socket_type::pair);
    input_monitor.set(zmq::sockopt::linger, 0);
    output_monitor.set(zmq::sockopt::linger, 0);
    input_monitor.connect(input_monitor_endpoint);
    output_monitor.connect(output_monitor_endpoint);
    stop_.store(false);
    thread_ = std::thread(&CurveServer::serve, this, std::move(handler), std::move(input_monitor),
                          std::move(output_monitor));
  } catch (const zmq::error_t& error) {
    return Error{std::string("cannot set up CURVE: ") + error.what()};
  }
  spdlog::info("CURVE on: {} authorised client keys", allowed_keys_.size());
  return {};
}

void CurveServer::serve(zmq::socket_t handler, zmq::socket_t input_monitor,
                        zmq::socket_t output_monitor) {
  LogLimiter limiter;
  std::vector<zmq::message_t> parts;
  zmq::message_t part;
  while (!stop_.load()) {
    zmq_pollitem_t items[] = {{handler.handle(), 0, ZMQ_POLLIN, 0},
                              {input_monitor.handle(), 0, ZMQ_POLLIN, 0},
                              {output_monitor.handle(), 0, ZMQ_POLLIN, 0}};
    try {
      zmq::poll(items, 3, std::chrono::milliseconds(50));
      for (int m = 1; m <= 2; ++m) {
        if ((items[m].revents & ZMQ_POLLIN) == 0) continue;
        zmq::socket_t& monitor = m == 1 ? input_monitor : output_monitor;
        // Two parts: u16 event + u32 value, then the endpoint.
        if (!monitor.recv(part, zmq::recv_flags::dontwait)) continue;
        std::uint16_t event = 0;
        if (part.size() >= 2) std::memcpy(&event, part.data(), 2);
        while (part.more() && monitor.recv(part, zmq::recv_flags::dontwait)) {
        }
        if ((event & handshake_failure_events) == 0) continue;
        handshake_failures_.fetch_add(1);
        std::uint64_t suppressed = 0;
        if (limiter.allow("handshake", wall_time_ns(), suppressed)) {
          spdlog::warn(
              "CURVE handshake failed on the {} socket (wrong server key or no CURVE) "
              "({} more suppressed)",
              m == 1 ? "input" : "output", suppressed);
        }
      }
      if ((items[0].revents & ZMQ_POLLIN) == 0) continue;
      parts.clear();
      do {
        if (!handler.recv(part, zmq::recv_flags::none)) break;
        parts.emplace_back(std::move(part));
      } while (parts.back().more());
      // ZAP 1.0 request: version, request id, domain, address, routing id, mechanism,
      // credentials (CURVE: the client's 32-byte public key).
      const bool well_formed = parts.size() >= 6 && part_text(parts[0]) == "1.0";
      const std::string mechanism = well_formed ? part_text(parts[5]) : "";
      const std::string address = well_formed ? part_text(parts[3]) : "";
      std::string client_key;
      bool allow = false;
      if (well_formed && mechanism == "CURVE" && parts.size() >= 7 && parts[6].size() == 32) {
        client_key = part_text(parts[6]);
        allow = allowed_keys_.contains(client_key);
      }
      std::string user_id;
      if (allow) {
        char z85[41] = {};
        zmq_z85_encode(z85, reinterpret_cast<const std::uint8_t*>(client_key.data()), 32);
        user_id = z85;
        allowed_.fetch_add(1);
      } else {
        denied_.fetch_add(1);
        std::uint64_t suppressed = 0;
        if (limiter.allow("denied", wall_time_ns(), suppressed)) {
          spdlog::warn(
              "CURVE: denied {} client from {} (key not in the allow list) ({} more "
              "suppressed)",
              mechanism.empty() ? "a" : mechanism, address, suppressed);
        }
      }
      const std::string request_id = parts.size() >= 2 ? part_text(parts[1]) : "";
      const std::string code = allow ? "200" : "400";
      const std::string text = allow ? "OK" : "unknown client key";
      handler.send(zmq::buffer(std::string_view("1.0")), zmq::send_flags::sndmore);
      handler.send(zmq::buffer(request_id), zmq::send_flags::sndmore);
      handler.send(zmq::buffer(code), zmq::send_flags::sndmore);
      handler.send(zmq::buffer(text), zmq::send_flags::sndmore);
      handler.send(zmq::buffer(user_id), zmq::send_flags::sndmore);
      handler.send(zmq::const_buffer(nullptr, 0), zmq::send_flags::none);
    } catch (const zmq::error_t& error) {
      if (error.num() == EINTR) continue;
      if (error.num() == ETERM) break;
      spdlog::error("CURVE handler: {}", error.what());
    }
  }
}

nlohmann::json CurveServer::to_json() const {
  return {{"curve", enabled()},
          {"allowed", allowed()},
          {"denied", denied()},
          {"handshake_failures", handshake_failures()}};
}

}  // namespace markerfill::server
