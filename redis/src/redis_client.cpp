#include "markerfill/redis/redis_client.hpp"

#include <hiredis/hiredis.h>
#include <sys/time.h>

#include <charconv>

namespace markerfill::redis {
namespace {

timeval to_timeval(int ms) {
  timeval tv{};
  tv.tv_sec = ms / 1000;
  tv.tv_usec = static_cast<suseconds_t>((ms % 1000) * 1000);
  return tv;
}

Reply convert(const redisReply* r) {
  Reply out;
  if (r == nullptr) return out;
  switch (r->type) {
    case REDIS_REPLY_INTEGER:
      out.type = Reply::Type::integer;
      out.integer = r->integer;
      break;
    case REDIS_REPLY_STRING:
      out.type = Reply::Type::string;
      out.text.assign(r->str, r->len);
      break;
    case REDIS_REPLY_STATUS:
      out.type = Reply::Type::status;
      out.text.assign(r->str, r->len);
      break;
    case REDIS_REPLY_ERROR:
      out.type = Reply::Type::error;
      out.text.assign(r->str, r->len);
      break;
    case REDIS_REPLY_ARRAY:
      out.type = Reply::Type::array;
      out.elements.reserve(r->elements);
      for (std::size_t i = 0; i < r->elements; ++i) out.elements.push_back(convert(r->element[i]));
      break;
    default:
      out.type = Reply::Type::nil;
  }
  return out;
}

struct ReplyDeleter {
  void operator()(void* reply) const { freeReplyObject(reply); }
};

}  // namespace

bool is_redis_url(std::string_view text) {
  return text.starts_with("redis://");
}

// Built by appending: GCC 12 warns (-Wrestrict, falsely) on "'" + std::string(...) chains.
Error url_error(std::string_view url, std::string_view problem) {
  std::string message = "'";
  message.append(url);
  message.append("'");
  message.append(problem);
  return Error{std::move(message)};
}

Expected<RedisEndpoint, Error> parse_redis_url(std::string_view url) {
  if (!is_redis_url(url)) return url_error(url, " is not redis://HOST:PORT");
  std::string_view rest = url.substr(8);
  if (!rest.empty() && rest.back() == '/') rest.remove_suffix(1);
  RedisEndpoint endpoint;
  const std::size_t colon = rest.rfind(':');
  std::string_view host = colon == std::string_view::npos ? rest : rest.substr(0, colon);
  if (colon != std::string_view::npos) {
    const std::string_view port = rest.substr(colon + 1);
    int value = 0;
    const auto parsed = std::from_chars(port.data(), port.data() + port.size(), value);
    if (port.empty() || parsed.ec != std::errc{} || parsed.ptr != port.data() + port.size() ||
        value < 1 || value > 65535) {
      return url_error(url, ": port must be 1..65535");
    }
    endpoint.port = value;
  }
  if (host.empty() || host.find('/') != std::string_view::npos) {
    return url_error(url, " is not redis://HOST:PORT");
  }
  endpoint.host = std::string(host);
  return endpoint;
}

const std::string* StreamEntry::field(std::string_view name) const {
  for (const auto& [key, value] : fields) {
    if (key == name) return &value;
  }
  return nullptr;
}

std::vector<StreamEntry> parse_entries(const Reply& reply) {
  std::vector<StreamEntry> entries;
  if (reply.type != Reply::Type::array) return entries;
  entries.reserve(reply.elements.size());
  for (const Reply& item : reply.elements) {
    if (item.type != Reply::Type::array || item.elements.size() != 2) continue;
    StreamEntry& entry = entries.emplace_back();
    entry.id = item.elements[0].text;
    const Reply& fields = item.elements[1];
    for (std::size_t i = 0; i + 1 < fields.elements.size(); i += 2) {
      entry.fields.emplace_back(fields.elements[i].text, fields.elements[i + 1].text);
    }
  }
  return entries;
}

std::vector<std::pair<std::string, std::vector<StreamEntry>>> parse_xread(const Reply& reply) {
  std::vector<std::pair<std::string, std::vector<StreamEntry>>> out;
  if (reply.type != Reply::Type::array) return out;
  for (const Reply& stream : reply.elements) {
    if (stream.type != Reply::Type::array || stream.elements.size() != 2) continue;
    out.emplace_back(stream.elements[0].text, parse_entries(stream.elements[1]));
  }
  return out;
}

std::optional<std::pair<std::uint64_t, std::uint64_t>> parse_stream_id(std::string_view id) {
  const std::size_t dash = id.find('-');
  if (dash == std::string_view::npos) return std::nullopt;
  std::uint64_t ms = 0;
  std::uint64_t seq = 0;
  const char* end = id.data() + dash;
  const auto a = std::from_chars(id.data(), end, ms);
  const auto b = std::from_chars(end + 1, id.data() + id.size(), seq);
  if (a.ec != std::errc{} || a.ptr != end || b.ec != std::errc{} ||
      b.ptr != id.data() + id.size() || dash == 0 || dash + 1 == id.size()) {
    return std::nullopt;
  }
  return std::pair{ms, seq};
}

bool stream_id_less(std::string_view a, std::string_view b) {
  return parse_stream_id(a) < parse_stream_id(b);
}

void RedisClient::ContextDeleter::operator()(redisContext* context) const {
  redisFree(context);
}

RedisClient::RedisClient(std::unique_ptr<redisContext, ContextDeleter> context,
                         RedisEndpoint endpoint)
    : context_(std::move(context)), endpoint_(std::move(endpoint)) {}
RedisClient::RedisClient(RedisClient&&) noexcept = default;
RedisClient& RedisClient::operator=(RedisClient&&) noexcept = default;
RedisClient::~RedisClient() = default;

Expected<RedisClient, RedisError> RedisClient::connect(const RedisEndpoint& endpoint,
                                                       int timeout_ms, int command_timeout_ms) {
  std::unique_ptr<redisContext, ContextDeleter> context(
      redisConnectWithTimeout(endpoint.host.c_str(), endpoint.port, to_timeval(timeout_ms)));
  const std::string where = endpoint.host + ":" + std::to_string(endpoint.port);
  if (!context) return RedisError{RedisErrorKind::connect, "cannot reach Redis at " + where};
  if (context->err != 0) {
    return RedisError{RedisErrorKind::connect,
                      "cannot reach Redis at " + where + ": " + context->errstr};
  }
  redisSetTimeout(context.get(), to_timeval(command_timeout_ms));
  return RedisClient(std::move(context), endpoint);
}

RedisError RedisClient::connection_error() const {
  std::string what = context_ && context_->err != 0 ? context_->errstr : "no reply";
  return RedisError{RedisErrorKind::connection, "Redis at " + endpoint_.host + ":" +
                                                    std::to_string(endpoint_.port) + ": " + what};
}

void RedisClient::set_timeout_ms(int timeout_ms) {
  redisSetTimeout(context_.get(), to_timeval(timeout_ms));
}

Expected<Reply, RedisError> RedisClient::command(std::span<const std::string_view> args) {
  append(args);
  Expected<std::vector<Reply>, RedisError> replies = flush();
  if (!replies) return replies.error();
  return std::move(replies->back());
}

Expected<Reply, RedisError> RedisClient::command(std::initializer_list<std::string_view> args) {
  return command(std::span<const std::string_view>(args.begin(), args.size()));
}

void RedisClient::append(std::span<const std::string_view> args) {
  std::vector<const char*> argv;
  std::vector<std::size_t> lengths;
  argv.reserve(args.size());
  lengths.reserve(args.size());
  for (std::string_view arg : args) {
    argv.push_back(arg.data());
    lengths.push_back(arg.size());
  }
  redisAppendCommandArgv(context_.get(), static_cast<int>(argv.size()), argv.data(),
                         lengths.data());
  ++queued_;
}

void RedisClient::append(std::initializer_list<std::string_view> args) {
  append(std::span<const std::string_view>(args.begin(), args.size()));
}

Expected<std::vector<Reply>, RedisError> RedisClient::flush() {
  std::vector<Reply> replies;
  replies.reserve(queued_);
  const std::size_t expected = queued_;
  queued_ = 0;
  for (std::size_t i = 0; i < expected; ++i) {
    void* raw = nullptr;
    if (redisGetReply(context_.get(), &raw) != REDIS_OK || raw == nullptr) {
      if (context_->err == 0) context_->err = REDIS_ERR_IO;
      return connection_error();
    }
    std::unique_ptr<void, ReplyDeleter> owned(raw);
    replies.push_back(convert(static_cast<const redisReply*>(raw)));
  }
  return replies;
}

}  // namespace markerfill::redis
