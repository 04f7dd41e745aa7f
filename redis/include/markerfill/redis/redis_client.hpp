#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "markerfill/common/expected.hpp"

struct redisContext;

namespace markerfill::redis {

// Where a Redis server listens, from "redis://HOST:PORT" (PORT defaults to 6379).
struct RedisEndpoint {
  std::string host;
  int port = 6379;
};

[[nodiscard]] bool is_redis_url(std::string_view text);
[[nodiscard]] Expected<RedisEndpoint, Error> parse_redis_url(std::string_view url);

enum class RedisErrorKind {
  connect,     // no connection could be made
  connection,  // the connection failed mid-command (the client must reconnect)
};

struct RedisError {
  RedisErrorKind kind = RedisErrorKind::connection;
  std::string message;
};

// One reply as Redis sent it. An error reply (`-ERR …`) is a value, not a RedisError: the
// caller decides (an XADD with an ID already written is refused that way on purpose).
struct Reply {
  enum class Type { nil, integer, string, status, error, array };
  Type type = Type::nil;
  std::int64_t integer = 0;
  std::string text;  // string, status and error replies
  std::vector<Reply> elements;

  [[nodiscard]] bool is_error() const { return type == Type::error; }
  [[nodiscard]] bool is_nil() const { return type == Type::nil; }
};

// One stream entry: its ID and field/value pairs.
struct StreamEntry {
  std::string id;
  std::vector<std::pair<std::string, std::string>> fields;
  // The value of `name`, or nullptr.
  [[nodiscard]] const std::string* field(std::string_view name) const;
};

// The entries of an XRANGE / XREVRANGE reply; an XREAD reply gives (key, entries) per stream.
[[nodiscard]] std::vector<StreamEntry> parse_entries(const Reply& reply);
[[nodiscard]] std::vector<std::pair<std::string, std::vector<StreamEntry>>> parse_xread(
    const Reply& reply);

// Stream IDs "ms-seq" compared numerically; std::nullopt for text that is not one.
[[nodiscard]] std::optional<std::pair<std::uint64_t, std::uint64_t>> parse_stream_id(
    std::string_view id);
// a < b as stream IDs (unparsable IDs sort first).
[[nodiscard]] bool stream_id_less(std::string_view a, std::string_view b);

// One blocking connection (hiredis redisContext), closed on destruction. After a
// RedisErrorKind::connection error the connection is dead: make a new client.
class RedisClient {
 public:
  // Connects within timeout_ms; commands then time out after command_timeout_ms.
  [[nodiscard]] static Expected<RedisClient, RedisError> connect(const RedisEndpoint& endpoint,
                                                                 int timeout_ms = 1000,
                                                                 int command_timeout_ms = 2000);
  RedisClient(RedisClient&&) noexcept;
  RedisClient& operator=(RedisClient&&) noexcept;
  ~RedisClient();
  RedisClient(const RedisClient&) = delete;
  RedisClient& operator=(const RedisClient&) = delete;

  // One command, arguments binary-safe.
  [[nodiscard]] Expected<Reply, RedisError> command(std::span<const std::string_view> args);
  [[nodiscard]] Expected<Reply, RedisError> command(std::initializer_list<std::string_view> args);
  // Pipelining: queue commands, then read one reply per queued command, in order.
  void append(std::span<const std::string_view> args);
  void append(std::initializer_list<std::string_view> args);
  [[nodiscard]] std::size_t queued() const { return queued_; }
  // Sends the queued commands and reads all their replies (a connection error loses them all).
  [[nodiscard]] Expected<std::vector<Reply>, RedisError> flush();
  // A command's socket timeout (XREAD BLOCK needs more than its block time).
  void set_timeout_ms(int timeout_ms);
  [[nodiscard]] const RedisEndpoint& endpoint() const { return endpoint_; }

 private:
  struct ContextDeleter {
    void operator()(redisContext* context) const;
  };
  RedisClient(std::unique_ptr<redisContext, ContextDeleter> context, RedisEndpoint endpoint);
  RedisError connection_error() const;

  std::unique_ptr<redisContext, ContextDeleter> context_;
  RedisEndpoint endpoint_;
  std::size_t queued_ = 0;
};

}  // namespace markerfill::redis
