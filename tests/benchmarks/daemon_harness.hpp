#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "bench_data.hpp"
#include "markerfill/engine/types.hpp"
#include "markerfill/protocol/latency_histogram.hpp"
#include "markerfill/server/config.hpp"

namespace markerfill::bench {

// One run of an in-process markerfilld (default Config, loopback TCP on ephemeral ports): a
// producer thread PUSHes `frames` frames of `frames_mm` (looped over its rows), paced at
// `send_rate_hz` (0 = as fast as the daemon accepts), announced at `stream_rate_hz` (which sets
// warm-up, lag and refit schedule); a subscriber thread on <stream>/ takes every live and
// smoothed frame until the end of stream.
struct DaemonRunSpec {
  engine::FrameMatrix frames_mm;  // NaN = missing
  std::int64_t frames = 0;
  double stream_rate_hz = 0.0;
  double send_rate_hz = 0.0;
  server::Config config;  // endpoints / signals / log level are overridden for loopback
  // Called by the producer thread every `progress_every` frames (0 = never) with the count.
  std::function<void(std::int64_t)> progress;
  std::int64_t progress_every = 0;
};

struct DaemonRunResult {
  bool ok = false;
  std::string problem;
  double seconds = 0.0;  // first frame sent → end of stream received
  std::int64_t sent = 0;
  std::uint64_t live_received = 0;
  std::uint64_t smoothed_received = 0;
  std::uint64_t live_lost = 0;  // gaps in the subscriber's sequence numbers + missing tail
  std::uint64_t smoothed_lost = 0;
  protocol::LatencyHistogram daemon_live;      // receive → publish, as the daemon measured it
  protocol::LatencyHistogram subscriber_live;  // capture → subscriber receipt (wall clocks)
  std::int64_t refits = 0;
  std::int64_t model_version = 0;
};

DaemonRunResult run_daemon(const DaemonRunSpec& spec);

// The same run with the daemon replaced by a relay with its socket types and poll loop but no
// engine (spec.config is ignored): each frame is decoded, held for compute_ns by a busy wait
// standing in for the engine, re-encoded and published as live and as smoothed; receive → live
// publish lands in daemon_live. The transport's own latency on this machine, under the same
// traffic and the same time per frame: the floor under the daemon's figures.
DaemonRunResult run_zmq_floor(const DaemonRunSpec& spec, std::int64_t compute_ns);

// Resident set of this process in bytes (VmRSS), 0 when unknown.
std::int64_t resident_bytes();

}  // namespace markerfill::bench
