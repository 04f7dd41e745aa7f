// markerfilld end to end over loopback TCP (an in-process Daemon with default settings, refits
// on): a producer PUSHes real recordings placed side by side (with 2 % of the samples in gaps),
// a subscriber takes every live and smoothed frame. Prints per scenario: input rate, frames,
// throughput, frames lost per topic, the daemon's live-path latency (receive → publish,
// steady clock) and the subscriber's end-to-end latency (capture → receipt, wall clock).
// Each paced scenario is followed by its ZeroMQ floor: the same traffic through a relay with
// the daemon's sockets and loop but no engine, a busy wait standing in for it (run_zmq_floor;
// by default as long as the daemon's median live path in that scenario, --floor-wait-ms sets
// it), so a tail the transport itself has on this machine is told apart from one the daemon
// adds, in the same sitting.
//
// Usage: markerfill_bench_daemon [--quick] [--seconds S] [--max-seconds S] [--no-refit]
//                                [--no-floor] [--floor-wait-ms MS] [--only TEXT]
//   full: paced 240 Hz × 200 markers and 1 000 Hz × 50 markers for S = 60 s each, then the
//   maximum rate at 50 and 200 markers (S = 20 s of stream each, --max-seconds); --quick: 3 s
//   paced, short max-rate runs (CI); --only: the scenarios whose name contains TEXT.
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "bench_data.hpp"
#include "daemon_harness.hpp"

namespace {

using markerfill::bench::DaemonRunResult;
using markerfill::bench::DaemonRunSpec;

struct Scenario {
  const char* name;
  Eigen::Index markers;
  double stream_rate_hz;
  double send_rate_hz;  // 0 = max
  double seconds;       // paced: duration; max: frames = seconds × stream rate
};

double ms(std::int64_t ns) {
  return static_cast<double>(ns) / 1e6;
}

void print_latency(const char* label, const markerfill::protocol::LatencyHistogram& h) {
  std::printf(
      "    %-34s p50 %7.3f  p99 %7.3f  p99.9 %7.3f  max %8.3f ms  (n %llu; >= 1 ms %llu, >= 2 ms "
      "%llu)\n",
      label, ms(h.quantile_ns(0.5)), ms(h.quantile_ns(0.99)), ms(h.quantile_ns(0.999)),
      ms(h.max_ns()), static_cast<unsigned long long>(h.count()),
      static_cast<unsigned long long>(h.count_at_least(1'000'000)),
      static_cast<unsigned long long>(h.count_at_least(2'000'000)));
}

}  // namespace

int main(int argc, char** argv) {
  double paced_seconds = 60.0;
  double max_seconds = 20.0;
  bool refit = true;
  bool floor = true;
  double floor_wait_ms = -1.0;  // < 0: the daemon's median live path in the same scenario
  std::string only;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--quick") == 0) {
      paced_seconds = 3.0;
      max_seconds = 4.0;
    } else if (std::strcmp(argv[i], "--no-refit") == 0) {
      refit = false;
    } else if (std::strcmp(argv[i], "--no-floor") == 0) {
      floor = false;
    } else if (std::strcmp(argv[i], "--floor-wait-ms") == 0 && i + 1 < argc) {
      floor_wait_ms = std::atof(argv[++i]);
    } else if (std::strcmp(argv[i], "--only") == 0 && i + 1 < argc) {
      only = argv[++i];
    } else if (std::strcmp(argv[i], "--seconds") == 0 && i + 1 < argc) {
      paced_seconds = std::atof(argv[++i]);
    } else if (std::strcmp(argv[i], "--max-seconds") == 0 && i + 1 < argc) {
      max_seconds = std::atof(argv[++i]);
    } else {
      std::fprintf(stderr,
                   "usage: %s [--quick] [--seconds S] [--max-seconds S] [--no-refit] [--no-floor] "
                   "[--floor-wait-ms MS] [--only TEXT]\n",
                   argv[0]);
      return 2;
    }
  }
  std::string source;
  const std::vector<markerfill::bench::Recording> recordings =
      markerfill::bench::load_complete_recordings(source);
  if (recordings.empty()) {
    std::fprintf(stderr, "no recordings found\n");
    return 1;
  }
  const std::vector<Scenario> scenarios = {
      {"paced 240 Hz x 200 markers", 200, 240.0, 240.0, paced_seconds},
      {"paced 1000 Hz x 50 markers", 50, 1000.0, 1000.0, paced_seconds},
      {"max rate, 50 markers (1000 Hz stream)", 50, 1000.0, 0.0, max_seconds},
      {"max rate, 200 markers (240 Hz stream)", 200, 240.0, 0.0, max_seconds},
  };
  std::printf(
      "markerfill_bench_daemon: in-process markerfilld, default settings%s, loopback "
      "TCP; data from %s\n",
      refit ? " (refits on)" : " but --no-refit", source.c_str());
  int failures = 0;
  for (const Scenario& s : scenarios) {
    if (!only.empty() && std::string(s.name).find(only) == std::string::npos) continue;
    DaemonRunSpec spec;
    spec.frames = static_cast<std::int64_t>(s.seconds * s.stream_rate_hz);
    std::string description;
    const Eigen::Index pattern = std::min<Eigen::Index>(spec.frames, 20000);
    spec.frames_mm = markerfill::bench::side_by_side(recordings, s.markers, pattern, description);
    markerfill::bench::punch_gaps(spec.frames_mm, 0.02, 7);
    spec.stream_rate_hz = s.stream_rate_hz;
    spec.send_rate_hz = s.send_rate_hz;
    spec.config.refit = refit;
    const DaemonRunResult r = markerfill::bench::run_daemon(spec);
    std::printf(
        "%s: %lld frames in %.2f s = %.0f frames/s; lost live %llu smoothed %llu; "
        "received live %llu smoothed %llu; model v%lld, %lld refits%s%s\n",
        s.name, static_cast<long long>(r.sent), r.seconds,
        r.seconds > 0 ? static_cast<double>(r.sent) / r.seconds : 0.0,
        static_cast<unsigned long long>(r.live_lost),
        static_cast<unsigned long long>(r.smoothed_lost),
        static_cast<unsigned long long>(r.live_received),
        static_cast<unsigned long long>(r.smoothed_received),
        static_cast<long long>(r.model_version), static_cast<long long>(r.refits),
        r.ok ? "" : "; FAILED: ", r.problem.c_str());
    print_latency("daemon live path (receive->publish)", r.daemon_live);
    print_latency("subscriber (capture->receipt)", r.subscriber_live);
    if (!r.ok || r.live_lost + r.smoothed_lost > 0) ++failures;
    if (floor && s.send_rate_hz > 0.0) {
      const std::int64_t wait_ns = floor_wait_ms >= 0.0
                                       ? static_cast<std::int64_t>(floor_wait_ms * 1e6)
                                       : r.daemon_live.quantile_ns(0.5);
      const DaemonRunResult f = markerfill::bench::run_zmq_floor(spec, wait_ns);
      std::printf(
          "  ZeroMQ floor: same traffic, the engine replaced by a %.3f ms busy wait: %lld frames, "
          "lost live %llu%s%s\n",
          ms(wait_ns), static_cast<long long>(f.sent), static_cast<unsigned long long>(f.live_lost),
          f.ok ? "" : "; FAILED: ", f.problem.c_str());
      print_latency("relay (receive->publish)", f.daemon_live);
      print_latency("subscriber (capture->receipt)", f.subscriber_live);
      if (!f.ok) ++failures;
    }
  }
  return failures == 0 ? 0 : 1;
}
