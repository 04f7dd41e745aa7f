// ViewServer over loopback with a Beast client: static files (and what is refused), the
// WebSocket replay of sticky messages, and the newest-frame-wins policy for a browser that
// does not read.
#include "view_server.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

namespace markerfill::clients {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = boost::beast::http;
namespace websocket = boost::beast::websocket;
using tcp = boost::asio::ip::tcp;

class ViewServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = std::filesystem::temp_directory_path() /
            ("markerfill_view_server_test_" + std::to_string(::getpid()));
    std::filesystem::remove_all(root_);
    write("index.html", "<!doctype html><title>t</title>");
    write("viewer.js", "export {};");
    write("node_modules/three/build/three.module.js", "export const REVISION = '0';");
    write("node_modules/puppeteer-core/package.json", "{}");
    write("sub/secret.txt", "no");
    server_ = std::make_unique<ViewServer>(root_);
    ASSERT_TRUE(server_->start("127.0.0.1", 0));
    ASSERT_NE(server_->port(), 0);
  }
  void TearDown() override {
    server_.reset();
    std::filesystem::remove_all(root_);
  }
  void write(const std::string& relative, const std::string& text) {
    const std::filesystem::path path = root_ / relative;
    std::filesystem::create_directories(path.parent_path());
    std::ofstream(path) << text;
  }
  http::response<http::string_body> get(const std::string& target) {
    asio::io_context io;
    beast::tcp_stream stream(io);
    stream.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), server_->port()));
    http::request<http::string_body> request(http::verb::get, target, 11);
    request.set(http::field::host, "127.0.0.1");
    http::write(stream, request);
    beast::flat_buffer buffer;
    http::response<http::string_body> response;
    http::read(stream, buffer, response);
    return response;
  }
  void open(websocket::stream<tcp::socket>& ws) {
    ws.next_layer().connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), server_->port()));
    ws.handshake("127.0.0.1", "/ws");
  }
  std::string read(websocket::stream<tcp::socket>& ws, bool& binary) {
    beast::flat_buffer buffer;
    ws.read(buffer);
    binary = ws.got_binary();
    return beast::buffers_to_string(buffer.data());
  }
  // Waits until `predicate` holds or 5 s pass (the server works on its own thread).
  template <class Predicate>
  bool eventually(Predicate predicate) {
    for (int i = 0; i < 500; ++i) {
      if (predicate()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return predicate();
  }

  std::filesystem::path root_;
  std::unique_ptr<ViewServer> server_;
};

TEST_F(ViewServerTest, ServesThePageAndThree) {
  http::response<http::string_body> index = get("/");
  EXPECT_EQ(index.result(), http::status::ok);
  EXPECT_EQ(index.body(), "<!doctype html><title>t</title>");
  EXPECT_EQ(index[http::field::content_type], "text/html; charset=utf-8");
  http::response<http::string_body> js = get("/node_modules/three/build/three.module.js?v=1");
  EXPECT_EQ(js.result(), http::status::ok);
  EXPECT_EQ(js[http::field::content_type], "text/javascript; charset=utf-8");
  EXPECT_EQ(get("/viewer.js").body(), "export {};");
}

TEST_F(ViewServerTest, RefusesEverythingElse) {
  for (const char* target : {"/../index.html", "/node_modules/puppeteer-core/package.json",
                             "/sub/secret.txt", "/missing.js", "/node_modules/three/build/",
                             "/node_modules/three/build/../../puppeteer-core/package.json",
                             "//etc/passwd", "/.hidden"}) {
    EXPECT_EQ(get(target).result(), http::status::not_found) << target;
  }
}

TEST_F(ViewServerTest, LateBrowserGetsTheNewestStickyMessagesThenFrames) {
  server_->publish_text("hello", R"({"type":"hello","n":1})");
  server_->publish_text("hello", R"({"type":"hello","n":2})");
  server_->set_initial_binary("TRIAL");
  asio::io_context io;
  websocket::stream<tcp::socket> ws(io);
  open(ws);
  bool binary = false;
  EXPECT_EQ(read(ws, binary), R"({"type":"hello","n":2})");
  EXPECT_FALSE(binary);
  EXPECT_EQ(read(ws, binary), "TRIAL");
  EXPECT_TRUE(binary);
  ASSERT_TRUE(eventually([&] { return server_->stats().clients == 1; }));
  server_->publish_frame("frame-1");
  EXPECT_EQ(read(ws, binary), "frame-1");
  EXPECT_TRUE(binary);
  EXPECT_TRUE(eventually([&] { return server_->stats().frames_sent == 1; }));
}

TEST_F(ViewServerTest, ASlowBrowserSeesTheNewestFrameAndDropsTheRest) {
  asio::io_context io;
  websocket::stream<tcp::socket> ws(io);
  open(ws);
  ASSERT_TRUE(eventually([&] { return server_->stats().clients == 1; }));
  // 1 MiB frames and a client that does not read: the socket buffers fill after a few, and
  // every later frame replaces the unsent one.
  const int published = 200;
  for (int i = 0; i < published; ++i) {
    std::string frame(1 << 20, static_cast<char>('a' + i % 26));
    frame.replace(0, 6, std::to_string(100000 + i));  // 6 digits
    server_->publish_frame(std::move(frame));
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ASSERT_TRUE(eventually([&] {
    const ViewServer::Stats s = server_->stats();
    // The rest: one write in flight (blocked) and one frame in the slot.
    return s.frames_sent + s.frames_dropped >= published - 2;
  })) << server_->stats().frames_sent
      << " sent, " << server_->stats().frames_dropped << " dropped";
  EXPECT_GT(server_->stats().frames_dropped, published / 2);
  // Reading now delivers what was in flight, then the newest frame, nothing older after it.
  std::string last;
  bool binary = false;
  const long to_read = published - server_->stats().frames_dropped;
  for (long i = 0; i < to_read; ++i) last = read(ws, binary);
  EXPECT_EQ(last.substr(0, 6), std::to_string(100000 + published - 1));
  EXPECT_EQ(last.size(), std::size_t{1} << 20);
}

TEST_F(ViewServerTest, ReportsAPortInUse) {
  ViewServer second(root_);
  const Expected<void, Error> started = second.start("127.0.0.1", server_->port());
  ASSERT_FALSE(started);
  EXPECT_NE(started.error().message.find("cannot listen"), std::string::npos)
      << started.error().message;
  EXPECT_FALSE(ViewServer(root_).start("not-an-ip", 0));
}

}  // namespace
}  // namespace markerfill::clients
