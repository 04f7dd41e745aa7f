#pragma once

#include <cstddef>
#include <memory>
#include <span>
#include <string_view>
#include <vector>

namespace markerfill::server {

// Where published messages go: an output sink, a fan-out over several, or a test double.
class Publisher {
 public:
  virtual ~Publisher() = default;
  // Sends one [topic, payload] message. Never blocks; false = this publisher refused it (a
  // full pipe in no-drop mode, a socket error). A sink that drops per subscriber returns true.
  virtual bool publish(std::string_view topic, std::span<const std::byte> payload) = 0;
};

// Publishes every message to each attached publisher, in attachment order.
class FanoutPublisher final : public Publisher {
 public:
  void attach(Publisher& publisher) { targets_.push_back(&publisher); }
  // True when every target took the message.
  bool publish(std::string_view topic, std::span<const std::byte> payload) override {
    bool all = true;
    for (Publisher* target : targets_) all = target->publish(topic, payload) && all;
    return all;
  }

 private:
  std::vector<Publisher*> targets_;
};

}  // namespace markerfill::server
