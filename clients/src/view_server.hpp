#pragma once

#include <atomic>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "markerfill/common/expected.hpp"

namespace markerfill::clients {

class ViewWebSocketSession;

// HTTP + WebSocket server of `markerfill view` (Boost.Beast), on its own I/O thread.
//
// GET serves the page and the three.js modules from `web_root` (index.html, the files next to
// it, and node_modules/three/{build,examples/jsm}/); `/ws` upgrades to a WebSocket that
// receives what the publish_* calls hand over. Publishing never blocks and never queues
// without bound: each browser has one slot for the newest binary frame (a frame that replaces
// an unsent one is dropped and counted) and a short queue of text messages, so a slow browser
// sees fewer frames rather than older ones.
class ViewServer {
 public:
  struct Stats {
    long clients = 0;         // WebSocket sessions open now
    long connections = 0;     // WebSocket sessions accepted so far
    long frames_sent = 0;     // binary frames written to browsers (summed over browsers)
    long frames_dropped = 0;  // frames replaced before a browser was ready for them
    long http_requests = 0;
  };

  explicit ViewServer(std::filesystem::path web_root);
  ~ViewServer();
  ViewServer(const ViewServer&) = delete;
  ViewServer& operator=(const ViewServer&) = delete;

  // Binds address:port (port 0 = ephemeral) and starts the I/O thread; a one-line reason on
  // failure.
  [[nodiscard]] Expected<void, Error> start(const std::string& address, std::uint16_t port);
  [[nodiscard]] std::uint16_t port() const { return port_; }

  // Thread-safe; called by the subscriber.
  void publish_frame(std::string bytes);
  // A JSON text message. Messages with the same key replace each other until sent; the newest
  // of each key is also sent to browsers that connect later.
  void publish_text(const std::string& key, std::string text);
  // A binary message every browser receives once on connecting (the file view's trial).
  void set_initial_binary(std::string bytes);

  [[nodiscard]] Stats stats() const;
  void stop();

 private:
  friend class ViewHttpSession;
  friend class ViewWebSocketSession;

  void accept_next();
  void flush();  // I/O thread: hands pending messages to every session
  void add_session(const std::shared_ptr<ViewWebSocketSession>& session);

  std::filesystem::path web_root_;
  boost::asio::io_context io_;
  boost::asio::ip::tcp::acceptor acceptor_;
  std::thread thread_;
  std::uint16_t port_ = 0;

  std::mutex mutex_;  // guards the members up to sessions_
  std::shared_ptr<const std::string> pending_frame_;
  std::map<std::string, std::shared_ptr<const std::string>> pending_texts_;
  std::map<std::string, std::shared_ptr<const std::string>> sticky_texts_;
  std::shared_ptr<const std::string> initial_binary_;
  bool flush_posted_ = false;

  std::vector<std::weak_ptr<ViewWebSocketSession>> sessions_;  // I/O thread only

  std::atomic<long> clients_{0};
  std::atomic<long> connections_{0};
  std::atomic<long> frames_sent_{0};
  std::atomic<long> frames_dropped_{0};
  std::atomic<long> http_requests_{0};
};

}  // namespace markerfill::clients
