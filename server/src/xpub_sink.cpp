#include "markerfill/server/xpub_sink.hpp"

#include <arpa/inet.h>
#include <linux/sockios.h>
#include <netinet/in.h>
#include <spdlog/spdlog.h>
#include <sys/ioctl.h>
#include <sys/socket.h>

#include <algorithm>
#include <cstring>
#include <limits>

namespace markerfill::server {
namespace {

constexpr int max_subscriptions_per_wakeup = 256;  // bounds the time between timer checks

// "address:port" of a connection's far end, "" when it has none (closed, not a socket).
std::string peer_of(int fd) {
  sockaddr_storage address{};
  socklen_t length = sizeof address;
  if (::getpeername(fd, reinterpret_cast<sockaddr*>(&address), &length) != 0) return {};
  char text[INET6_ADDRSTRLEN] = {};
  int port = 0;
  if (address.ss_family == AF_INET) {
    const auto* in = reinterpret_cast<const sockaddr_in*>(&address);
    ::inet_ntop(AF_INET, &in->sin_addr, text, sizeof text);
    port = ntohs(in->sin_port);
  } else if (address.ss_family == AF_INET6) {
    const auto* in = reinterpret_cast<const sockaddr_in6*>(&address);
    ::inet_ntop(AF_INET6, &in->sin6_addr, text, sizeof text);
    port = ntohs(in->sin6_port);
  } else {
    return {};
  }
  return std::string(text) + ":" + std::to_string(port);
}

}  // namespace

XpubSink::XpubSink(zmq::context_t& context, int high_water_mark, std::int64_t queue_budget_bytes)
    : socket_(context, zmq::socket_type::xpub),
      high_water_mark_(high_water_mark),
      queue_budget_bytes_(queue_budget_bytes) {
  if (queue_budget_bytes_ <= 0) return;
  // Before bind: every accepted connection is reported.
  const std::string endpoint =
      "inproc://markerfill-xpub-monitor-" + std::to_string(reinterpret_cast<std::uintptr_t>(this));
  if (zmq_socket_monitor(socket_.handle(), endpoint.c_str(),
                         ZMQ_EVENT_ACCEPTED | ZMQ_EVENT_DISCONNECTED | ZMQ_EVENT_CLOSED) != 0) {
    spdlog::warn("no socket monitor for the output: the output-queue budget is off");
    return;
  }
  monitor_.emplace(context, zmq::socket_type::pair);
  monitor_->set(zmq::sockopt::linger, 0);
  monitor_->connect(endpoint);
}

XpubSink::~XpubSink() {
  if (monitor_) (void)zmq_socket_monitor(socket_.handle(), nullptr, 0);
}

void XpubSink::read_monitor() {
  if (!monitor_) return;
  zmq::message_t event;
  zmq::message_t address;
  while (monitor_->recv(event, zmq::recv_flags::dontwait)) {
    if (event.more()) (void)monitor_->recv(address, zmq::recv_flags::none);
    if (event.size() < 6) continue;
    std::uint16_t kind = 0;
    std::uint32_t value = 0;
    std::memcpy(&kind, event.data(), 2);
    std::memcpy(&value, static_cast<const char*>(event.data()) + 2, 4);
    const int fd = static_cast<int>(value);
    if (kind == ZMQ_EVENT_ACCEPTED) {
      peers_[fd] = Peer{};
      peers_[fd].address = peer_of(fd);
    } else {
      peers_.erase(fd);
    }
  }
}

std::uint64_t XpubSink::held_bytes(const Peer& peer) const {
  const std::uint64_t since = counters_.published_bytes - peer.stalled_at_bytes;
  if (high_water_mark_ <= 0) return since;
  return std::min<std::uint64_t>(
      since, static_cast<std::uint64_t>(high_water_mark_) * largest_message_bytes_);
}

void XpubSink::check_queues() {
  if (!monitor_) return;
  read_monitor();
  std::uint64_t held = 0;
  for (auto& [fd, peer] : peers_) {
    int outq = 0;
    if (::ioctl(fd, SIOCOUTQ, &outq) != 0) continue;
    // Unsent bytes that did not move since the last check: the far end reads nothing.
    const bool stuck = outq > 0 && outq == peer.outq_bytes;
    if (stuck && !peer.stalled) peer.stalled_at_bytes = counters_.published_bytes;
    peer.stalled = stuck;
    peer.outq_bytes = outq;
    if (peer.stalled) held += held_bytes(peer);
  }
  const auto budget = static_cast<std::uint64_t>(queue_budget_bytes_);
  while (held > budget) {
    auto slowest = peers_.end();
    for (auto it = peers_.begin(); it != peers_.end(); ++it) {
      if (it->second.stalled &&
          (slowest == peers_.end() || held_bytes(it->second) > held_bytes(slowest->second))) {
        slowest = it;
      }
    }
    if (slowest == peers_.end()) break;
    const std::uint64_t bytes = held_bytes(slowest->second);
    // The descriptor is still that connection (not one reused since): same far end.
    if (!slowest->second.address.empty() && peer_of(slowest->first) == slowest->second.address) {
      (void)::shutdown(slowest->first, SHUT_RDWR);
      ++counters_.subscribers_cut;
      spdlog::warn(
          "output queue budget ({} bytes) exceeded: subscriber {} cut, stalled holding about {} "
          "bytes ({} cut so far)",
          budget, slowest->second.address, bytes, counters_.subscribers_cut);
    }
    held -= std::min(held, bytes);
    peers_.erase(slowest);
  }
  held_estimate_bytes_ = held;
}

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
    counters_.published_bytes += topic.size() + payload.size();
    largest_message_bytes_ = std::max(largest_message_bytes_, topic.size() + payload.size());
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
          {"unsubscriptions", counters_.unsubscriptions},
          {"queue_budget_bytes", queue_budget_bytes_},
          {"queued_bytes_estimate", held_estimate_bytes_},
          {"connections", peers_.size()},
          {"subscribers_cut", counters_.subscribers_cut}};
}

void XpubSink::close() {
  if (monitor_) {
    (void)zmq_socket_monitor(socket_.handle(), nullptr, 0);
    monitor_->close();
    monitor_.reset();
  }
  socket_.close();
}

}  // namespace markerfill::server
