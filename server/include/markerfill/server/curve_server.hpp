#pragma once

#include <atomic>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <thread>
#include <zmq.hpp>

#include "markerfill/common/expected.hpp"
#include "markerfill/server/config.hpp"

namespace markerfill::server {

// CURVE for markerfilld's two sockets: both become CURVE servers with the daemon's secret key,
// and a ZAP handler thread (REP on inproc://zeromq.zap.01 in the daemon's context) admits only
// the client public keys of the allow list. An admitted connection's messages carry its Z85
// public key as the "User-Id" property; that is who owns the streams it opens. Denied
// handshakes and handshake failures (wrong server key, a plain-text peer) are counted and
// logged at most once per second per kind.
class CurveServer {
 public:
  CurveServer() = default;
  ~CurveServer();
  CurveServer(const CurveServer&) = delete;
  CurveServer& operator=(const CurveServer&) = delete;

  // Without curve_key_file: does nothing. Else reads the keys, starts the ZAP handler and makes
  // both sockets CURVE servers; call before binding them. An error line on failure.
  [[nodiscard]] Expected<void, Error> configure(const Config& config, zmq::context_t& context,
                                                zmq::socket_t& input, zmq::socket_t& output);
  // Joins the handler thread (before the context is closed). Idempotent.
  void stop();

  [[nodiscard]] bool enabled() const { return thread_.joinable(); }
  [[nodiscard]] std::uint64_t denied() const { return denied_.load(); }
  [[nodiscard]] std::uint64_t allowed() const { return allowed_.load(); }
  [[nodiscard]] std::uint64_t handshake_failures() const { return handshake_failures_.load(); }
  [[nodiscard]] nlohmann::json to_json() const;

 private:
  void serve(zmq::socket_t handler, zmq::socket_t input_monitor, zmq::socket_t output_monitor);

  std::set<std::string> allowed_keys_;  // 32-byte binary public keys
  std::thread thread_;
  std::atomic<bool> stop_{false};
  std::atomic<std::uint64_t> allowed_{0};
  std::atomic<std::uint64_t> denied_{0};
  std::atomic<std::uint64_t> handshake_failures_{0};
};

// Who sent a message: the CURVE client key ("User-Id") when there is one, else the peer's
// address ("Peer-Address", tcp only), else "". Valid while `message` is (libzmq owns the text),
// so the per-frame ownership check allocates nothing.
[[nodiscard]] std::string_view message_owner(const zmq::message_t& message);

}  // namespace markerfill::server
