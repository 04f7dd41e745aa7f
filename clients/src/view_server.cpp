#include "view_server.hpp"

#include <boost/asio/post.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <deque>
#include <fstream>
#include <sstream>
#include <utility>

#include "tcp_listen.hpp"

namespace markerfill::clients {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = boost::beast::http;
namespace websocket = boost::beast::websocket;
using tcp = boost::asio::ip::tcp;

namespace {

// Text messages waiting for one browser; beyond this the oldest are dropped (they are
// periodic status and metadata, so a newer one follows).
constexpr std::size_t max_queued_texts = 32;

const char* content_type(const std::filesystem::path& path) {
  const std::string ext = path.extension().string();
  if (ext == ".html") return "text/html; charset=utf-8";
  if (ext == ".js" || ext == ".mjs") return "text/javascript; charset=utf-8";
  if (ext == ".css") return "text/css; charset=utf-8";
  if (ext == ".json") return "application/json";
  if (ext == ".png") return "image/png";
  if (ext == ".svg") return "image/svg+xml";
  return "application/octet-stream";
}

// The file under `root` that an URL path names, or nullopt when the path is not one we serve:
// only the page's own files and the three.js module trees, no "..", no hidden files.
std::optional<std::filesystem::path> resolve_static(const std::filesystem::path& root,
                                                    std::string_view target) {
  const std::size_t query = target.find_first_of("?#");
  std::string path(target.substr(0, query));
  if (path.empty() || path.front() != '/') return std::nullopt;
  if (path == "/") path = "/index.html";
  if (path.find("..") != std::string::npos || path.find('\\') != std::string::npos ||
      path.find("//") != std::string::npos || path.find("/.") != std::string::npos) {
    return std::nullopt;
  }
  const std::string relative = path.substr(1);
  const bool top_level = relative.find('/') == std::string::npos;
  const bool three = relative.rfind("node_modules/three/build/", 0) == 0 ||
                     relative.rfind("node_modules/three/examples/jsm/", 0) == 0;
  if (!top_level && !three) return std::nullopt;
  return root / relative;
}

}  // namespace

// One browser's WebSocket. Lives on the I/O thread; one write in flight at a time.
class ViewWebSocketSession : public std::enable_shared_from_this<ViewWebSocketSession> {
 public:
  ViewWebSocketSession(ViewServer& server, tcp::socket socket)
      : server_(server), ws_(std::move(socket)) {}

  ~ViewWebSocketSession() {
    if (accepted_) --server_.clients_;
  }

  void accept(http::request<http::string_body> request) {
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.set_option(websocket::stream_base::decorator([](websocket::response_type& response) {
      response.set(http::field::server, "markerfill-view");
    }));
    ws_.async_accept(
        request, [self = shared_from_this()](beast::error_code error) { self->on_accept(error); });
  }

  void offer_text(std::shared_ptr<const std::string> text, bool binary = false) {
    if (!accepted_ || closed_) return;
    if (texts_.size() >= max_queued_texts) texts_.pop_front();
    texts_.push_back({std::move(text), binary});
    write_next();
  }

  void offer_frame(std::shared_ptr<const std::string> frame) {
    if (!accepted_ || closed_) return;
    if (frame_) ++server_.frames_dropped_;
    frame_ = std::move(frame);
    write_next();
  }

  void close() {
    if (closed_) return;
    closed_ = true;
    beast::error_code ignored;
    beast::get_lowest_layer(ws_).socket().close(ignored);
  }

 private:
  struct Outgoing {
    std::shared_ptr<const std::string> bytes;
    bool binary = false;
  };

  void on_accept(beast::error_code error) {
    if (error) return;
    accepted_ = true;
    ++server_.clients_;
    ++server_.connections_;
    server_.add_session(shared_from_this());
    read_next();
  }

  // Reads (and ignores) what the page sends, to notice when it goes away.
  void read_next() {
    ws_.async_read(read_buffer_, [self = shared_from_this()](beast::error_code error, std::size_t) {
      if (error) {
        self->closed_ = true;
        return;
      }
      self->read_buffer_.consume(self->read_buffer_.size());
      self->read_next();
    });
  }

  void write_next() {
    if (writing_ || closed_) return;
    if (!texts_.empty()) {
      current_ = std::move(texts_.front());
      texts_.pop_front();
    } else if (frame_) {
      current_ = {std::move(frame_), true};
      frame_.reset();
      current_is_frame_ = true;
    } else {
      return;
    }
    writing_ = true;
    ws_.binary(current_.binary);
    ws_.async_write(asio::buffer(current_.bytes->data(), current_.bytes->size()),
                    [self = shared_from_this()](beast::error_code error, std::size_t) {
                      self->on_write(error);
                    });
  }

  void on_write(beast::error_code error) {
    writing_ = false;
    if (current_is_frame_ && !error) ++server_.frames_sent_;
    current_is_frame_ = false;
    current_ = {};
    if (error) {
      closed_ = true;
      return;
    }
    write_next();
  }

  ViewServer& server_;
  websocket::stream<beast::tcp_stream> ws_;
  beast::flat_buffer read_buffer_;
  std::deque<Outgoing> texts_;
  std::shared_ptr<const std::string> frame_;
  Outgoing current_;
  bool current_is_frame_ = false;
  bool writing_ = false;
  bool accepted_ = false;
  bool closed_ = false;
};

// One HTTP connection: static files, or the upgrade to ViewWebSocketSession on /ws.
class ViewHttpSession : public std::enable_shared_from_this<ViewHttpSession> {
 public:
  ViewHttpSession(ViewServer& server, tcp::socket socket)
      : server_(server), stream_(std::move(socket)) {}

  void start() { read_next(); }

 private:
  void read_next() {
    request_ = {};
    stream_.expires_after(std::chrono::seconds(30));
    http::async_read(stream_, buffer_, request_,
                     [self = shared_from_this()](beast::error_code error, std::size_t) {
                       self->on_read(error);
                     });
  }

  void on_read(beast::error_code error) {
    if (error) return;  // closed, timed out or malformed: drop the connection
    ++server_.http_requests_;
    if (websocket::is_upgrade(request_)) {
      if (request_.target() != "/ws") {
        respond(http::status::not_found, "text/plain", "no WebSocket here; use /ws\n");
        return;
      }
      stream_.expires_never();
      auto session = std::make_shared<ViewWebSocketSession>(server_, stream_.release_socket());
      session->accept(std::move(request_));
      return;
    }
    if (request_.method() != http::verb::get && request_.method() != http::verb::head) {
      respond(http::status::method_not_allowed, "text/plain", "GET only\n");
      return;
    }
    const std::optional<std::filesystem::path> path = resolve_static(
        server_.web_root_, std::string_view(request_.target().data(), request_.target().size()));
    std::ifstream file;
    if (path) file.open(*path, std::ios::binary);
    if (!path || !file || std::filesystem::is_directory(*path)) {
      respond(http::status::not_found, "text/plain", "not found\n");
      return;
    }
    std::ostringstream contents;
    contents << file.rdbuf();
    respond(http::status::ok, content_type(*path), std::move(contents).str());
  }

  void respond(http::status status, const char* type, std::string body) {
    auto response = std::make_shared<http::response<http::string_body>>(status, request_.version());
    response->set(http::field::server, "markerfill-view");
    response->set(http::field::content_type, type);
    response->set(http::field::cache_control, "no-cache");
    response->keep_alive(request_.keep_alive());
    const bool head = request_.method() == http::verb::head;
    response->body() = std::move(body);
    response->prepare_payload();
    if (head) response->body().clear();
    http::async_write(stream_, *response,
                      [self = shared_from_this(), response](beast::error_code error, std::size_t) {
                        if (error || !response->keep_alive()) {
                          beast::error_code ignored;
                          self->stream_.socket().shutdown(tcp::socket::shutdown_send, ignored);
                          return;
                        }
                        self->read_next();
                      });
  }

  ViewServer& server_;
  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  http::request<http::string_body> request_;
};

ViewServer::ViewServer(std::filesystem::path web_root)
    : web_root_(std::move(web_root)), acceptor_(io_) {}

ViewServer::~ViewServer() {
  stop();
}

Expected<void, Error> ViewServer::start(const std::string& address, std::uint16_t port) {
  if (Expected<void, Error> listening = listen_tcp(acceptor_, address, port); !listening) {
    return listening.error();
  }
  port_ = acceptor_.local_endpoint().port();
  accept_next();
  thread_ = std::thread([this] { io_.run(); });
  return {};
}

void ViewServer::accept_next() {
  acceptor_.async_accept([this](beast::error_code error, tcp::socket socket) {
    if (error) {
      if (error == asio::error::operation_aborted || !acceptor_.is_open()) return;
    } else {
      std::make_shared<ViewHttpSession>(*this, std::move(socket))->start();
    }
    accept_next();
  });
}

void ViewServer::publish_frame(std::string bytes) {
  auto frame = std::make_shared<const std::string>(std::move(bytes));
  std::lock_guard lock(mutex_);
  // A frame the I/O thread has not handed to the sessions yet is replaced: it is dropped too.
  if (pending_frame_) ++frames_dropped_;
  pending_frame_ = std::move(frame);
  if (!flush_posted_) {
    flush_posted_ = true;
    asio::post(io_, [this] { flush(); });
  }
}

void ViewServer::publish_text(const std::string& key, std::string text) {
  auto message = std::make_shared<const std::string>(std::move(text));
  std::lock_guard lock(mutex_);
  pending_texts_[key] = message;
  sticky_texts_[key] = std::move(message);
  if (!flush_posted_) {
    flush_posted_ = true;
    asio::post(io_, [this] { flush(); });
  }
}

void ViewServer::set_initial_binary(std::string bytes) {
  auto message = std::make_shared<const std::string>(std::move(bytes));
  std::lock_guard lock(mutex_);
  initial_binary_ = std::move(message);
}

void ViewServer::flush() {
  std::shared_ptr<const std::string> frame;
  std::map<std::string, std::shared_ptr<const std::string>> texts;
  {
    std::lock_guard lock(mutex_);
    frame = std::move(pending_frame_);
    pending_frame_.reset();
    texts.swap(pending_texts_);
    flush_posted_ = false;
  }
  std::erase_if(sessions_,
                [](const std::weak_ptr<ViewWebSocketSession>& s) { return s.expired(); });
  for (const std::weak_ptr<ViewWebSocketSession>& weak : sessions_) {
    const std::shared_ptr<ViewWebSocketSession> session = weak.lock();
    if (!session) continue;
    for (const auto& [key, text] : texts) session->offer_text(text);
    if (frame) session->offer_frame(frame);
  }
}

void ViewServer::add_session(const std::shared_ptr<ViewWebSocketSession>& session) {
  std::vector<std::shared_ptr<const std::string>> texts;
  std::shared_ptr<const std::string> initial;
  {
    std::lock_guard lock(mutex_);
    for (const auto& [key, text] : sticky_texts_) texts.push_back(text);
    initial = initial_binary_;
  }
  for (const auto& text : texts) session->offer_text(text);
  if (initial) session->offer_text(initial, true);
  sessions_.push_back(session);
}

ViewServer::Stats ViewServer::stats() const {
  Stats s;
  s.clients = clients_.load();
  s.connections = connections_.load();
  s.frames_sent = frames_sent_.load();
  s.frames_dropped = frames_dropped_.load();
  s.http_requests = http_requests_.load();
  return s;
}

void ViewServer::stop() {
  if (thread_.joinable()) {
    asio::post(io_, [this] {
      beast::error_code ignored;
      acceptor_.close(ignored);
      for (const auto& weak : sessions_) {
        if (auto session = weak.lock()) session->close();
      }
      io_.stop();
    });
    thread_.join();
  }
}

}  // namespace markerfill::clients
