#pragma once

#include <atomic>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "markerfill/protocol/dispatch.hpp"
#include "markerfill/redis/redis_client.hpp"
#include "markerfill/server/config.hpp"
#include "markerfill/server/publisher.hpp"
#include "markerfill/server/stream_processor.hpp"

namespace markerfill::server {

struct FleetCounters {
  std::uint64_t entries_in = 0;          // input entries read
  std::uint64_t outputs_written = 0;     // XADDs Redis took
  std::uint64_t duplicates_refused = 0;  // XADDs refused: that ID was written already
  std::uint64_t output_errors = 0;       // other refusals
  std::uint64_t takeovers = 0;           // streams claimed
  std::uint64_t handovers = 0;           // streams released on purpose (balance, shutdown)
  std::uint64_t leases_lost = 0;         // streams another worker took from us
  std::uint64_t checkpoints = 0;
  std::uint64_t redis_losses = 0;  // times the connection to Redis failed
  std::uint64_t reconnects = 0;
};

// markerfilld --redis: one worker of a fleet sharing Redis Streams (docs/fleet.md). Takes
// streams by lease, processes markerfill:in:<S> with the daemon's StreamProcessor, writes
// markerfill:out:<S>:{live,smoothed} under the input entries' IDs, checkpoints, hands streams
// over. Single-threaded (model fits run through std::async).
class RedisWorker final {
 public:
  RedisWorker(Config config, redis::RedisEndpoint endpoint);
  ~RedisWorker();
  RedisWorker(const RedisWorker&) = delete;
  RedisWorker& operator=(const RedisWorker&) = delete;

  // Connects to Redis; the one-line error when it is unreachable.
  [[nodiscard]] Expected<void, Error> connect();
  // Runs until request_stop() (or SIGINT/SIGTERM with handle_signals), then checkpoints and
  // releases every stream. Returns the exit code.
  int run();
  void request_stop() { stop_requested_.store(true); }
  [[nodiscard]] const std::string& name() const { return name_; }

 private:
  struct Owned;
  class OutputPublisher;

  void maintain();      // leases, balance, claims, status, checkpoints
  bool renew_leases();  // false: the connection failed
  bool balance();       // claims free streams up to the quota, releases above it
  bool claim(const std::string& stream);
  void release(const std::string& stream, bool handover);
  bool read_and_process();  // one XREAD over the owned streams
  void process_entry(Owned& owned, const redis::StreamEntry& entry);
  bool flush_outputs();  // the queued XADDs; false: the connection failed
  void write_checkpoint(Owned& owned);
  void end_stream(Owned& owned);
  bool publish_status();
  void connection_lost(const std::string& what);
  bool reconnect();
  bool reacquire_leases();

  Config config_;
  redis::RedisEndpoint endpoint_;
  std::string name_;
  std::optional<redis::RedisClient> client_;
  std::map<std::string, std::unique_ptr<Owned>, std::less<>> owned_;
  std::vector<std::vector<std::string>> outbound_;  // queued commands (kept across a reconnect)
  std::atomic<bool> stop_requested_{false};
  FleetCounters counters_;
  std::int64_t lease_ms_;
  std::int64_t next_maintain_ns_ = 0;
  std::int64_t next_renew_ns_ = 0;  // leases are renewed this often, also within a batch
  std::int64_t next_release_ns_ = 0;
  std::int64_t disconnected_since_ns_ = 0;
  std::int64_t backoff_ms_ = 50;
  std::int64_t next_retry_ns_ = 0;
  std::string max_len_;
  std::int64_t started_ns_ = 0;
  std::size_t fleet_streams_ = 0;
  std::size_t fleet_workers_ = 0;
};

// markerfilld --redis URL: connect (exit 1 with one line when Redis is unreachable) and run.
int redis_worker_main(const Config& config);

}  // namespace markerfill::server
