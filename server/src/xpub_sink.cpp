#include "markerfill/server/xpub_sink.hpp"

#include <spdlog/spdlog.h>

namespace markerfill::server {
namespace {

constexpr int max_subscriptions_per_wakeup = 256;  // bounds the time between timer checks

}  // namespace

XpubSink::XpubSink(zmq::context_t& context, int high_water_mark)
    : socket_(context, zmq::socket_type::xpub), high_water_mark_(high_water_mark) {}

Expected<void, Error> XpubSink::bind(const std::string& endpoint) {
  try {
    socket_.set(zmq::sockopt::sndhwm, high_water_mark_);
    // Drop mode (no ZMQ_XPUB_NODROP): a full pipe drops for that subscriber only, and a send
    // never fails for the others.
    socket_.set(zmq::sockopt::xpub_verbose, true);  // every subscribe, for late-joiner metadata
    socket_.set(zmq::sockopt::linger, 300);         // final frames still leave; exit < 1 s
  } catch (const zmq::error_t& error) {
    return Error{std::string("cannot configure the output socket: ") + error.what()};
  }
  try {
    socket_.bind(endpoint);
  } catch (const zmq::error_t& error) {
    return Error{"cannot bind output " + endpoint + ": " + error.what()};
  }
  endpoint_ = socket_.get(zmq::sockopt::last_endpoint);
  return {};
}

bool XpubSink::publish(std::string_view topic, std::span<const std::byte> payload) {
  try {
    // In drop mode a send does not fail on a full pipe; dontwait only guards against a bug.
    if (!socket_.send(zmq::const_buffer(topic.data(), topic.size()),
                      zmq::send_flags::sndmore | zmq::send_flags::dontwait)) {
      ++counters_.refused;
      return false;
    }
    (void)socket_.send(zmq::const_buffer(payload.data(), payload.size()), zmq::send_flags::none);
  } catch (const zmq::error_t& error) {
    ++counters_.refused;
    spdlog::error("publish on {} failed: {}", topic, error.what());
    return false;
  }
  ++counters_.published;
  return true;
}

void XpubSink::on_readable(const SubscribeHandler& subscribed) {
  zmq::message_t message;
  for (int i = 0; i < max_subscriptions_per_wakeup; ++i) {
    if (!socket_.recv(message, zmq::recv_flags::dontwait)) break;
    const auto* data = static_cast<const char*>(message.data());
    if (message.size() < 1) continue;
    if (data[0] == 0) {
      ++counters_.unsubscriptions;
      continue;
    }
    if (data[0] != 1) continue;
    ++counters_.subscriptions;
    subscribed(std::string_view(data + 1, message.size() - 1));
  }
}

nlohmann::json XpubSink::status() const {
  return {{"kind", "xpub"},
          {"endpoint", endpoint_},
          {"high_water_mark", high_water_mark_},
          {"drop", "per_subscriber"},
          {"published", counters_.published},
          {"refused", counters_.refused},
          {"subscriptions", counters_.subscriptions},
          {"unsubscriptions", counters_.unsubscriptions}};
}

void XpubSink::close() {
  socket_.close();
}

}  // namespace markerfill::server
