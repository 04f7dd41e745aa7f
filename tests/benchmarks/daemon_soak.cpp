// Soak: one long stream through an in-process markerfilld (default settings, refits on) over
// loopback TCP, 50 markers of real recordings side by side with 2 % of the samples in gaps,
// paced at --rate (default 1 000 Hz, the stream's rate; 0 = as fast as the daemon accepts,
// which fills the input queues and measures them too). Prints the process's resident set
// (daemon, producer and subscriber together) every tenth of the run, and the growth from the
// end of warm-up (the first sample after three warm-ups and a tenth of the run) to the end.
// Target: < 5 %.
//
// Usage: markerfill_bench_daemon_soak [--quick] [--frames N] [--rate HZ]
//   full: 1 000 000 frames (about 17 min at 1 000 Hz); --quick: 10 000 frames
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "bench_data.hpp"
#include "daemon_harness.hpp"

int main(int argc, char** argv) {
  std::int64_t frames = 1'000'000;
  double rate_hz = 1000.0;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--quick") == 0) {
      frames = 10'000;
    } else if (std::strcmp(argv[i], "--frames") == 0 && i + 1 < argc) {
      frames = std::atoll(argv[++i]);
    } else if (std::strcmp(argv[i], "--rate") == 0 && i + 1 < argc) {
      rate_hz = std::atof(argv[++i]);
    } else {
      std::fprintf(stderr, "usage: %s [--quick] [--frames N] [--rate HZ]\n", argv[0]);
      return 2;
    }
  }
  std::string source;
  const auto recordings = markerfill::bench::load_complete_recordings(source);
  if (recordings.empty() || frames < 10) {
    std::fprintf(stderr, "no recordings found (or --frames < 10)\n");
    return 1;
  }
  markerfill::bench::DaemonRunSpec spec;
  std::string description;
  spec.frames_mm = markerfill::bench::side_by_side(
      recordings, 50, std::min<std::int64_t>(frames, 20000), description);
  markerfill::bench::punch_gaps(spec.frames_mm, 0.02, 11);
  spec.frames = frames;
  spec.stream_rate_hz = 1000.0;
  spec.send_rate_hz = rate_hz;
  spec.progress_every = frames / 10;
  std::vector<std::int64_t> rss;
  spec.progress = [&](std::int64_t sent) {
    const std::int64_t now = markerfill::bench::resident_bytes();
    rss.push_back(now);
    std::printf("  %9lld frames sent: RSS %.1f MiB\n", static_cast<long long>(sent),
                static_cast<double>(now) / (1024.0 * 1024.0));
    std::fflush(stdout);
  };
  std::printf(
      "markerfill_bench_daemon_soak: %lld frames, 50 markers, 1000 Hz stream sent at "
      "%s, refits on; data from %s\n",
      static_cast<long long>(frames),
      rate_hz > 0 ? (std::to_string(static_cast<long>(rate_hz)) + " Hz").c_str() : "max",
      source.c_str());
  const markerfill::bench::DaemonRunResult r = markerfill::bench::run_daemon(spec);
  // Warm-up ends with the first model (2 s of frames, then the fit and the held frames' filter
  // run): the baseline is the first sample at or after three warm-ups and a tenth of the run.
  const std::int64_t warmup_frames = static_cast<std::int64_t>(2.0 * spec.stream_rate_hz);
  const std::int64_t settled = std::max(3 * warmup_frames, frames / 10);
  std::size_t base = 0;
  while (base + 1 < rss.size() &&
         static_cast<std::int64_t>(base + 1) * spec.progress_every < settled) {
    ++base;
  }
  const std::int64_t base_rss = rss.empty() ? 0 : rss[base];
  const double growth =
      rss.size() >= 2 && base_rss > 0
          ? 100.0 * static_cast<double>(rss.back() - base_rss) / static_cast<double>(base_rss)
          : 0.0;
  std::printf(
      "soak: %lld frames in %.1f s (%.0f frames/s), lost live %llu smoothed %llu, %lld "
      "refits; RSS after warm-up (%lld frames) %.1f MiB, at the end %.1f MiB: growth "
      "%.2f %%%s%s\n",
      static_cast<long long>(r.sent), r.seconds,
      r.seconds > 0 ? static_cast<double>(r.sent) / r.seconds : 0.0,
      static_cast<unsigned long long>(r.live_lost),
      static_cast<unsigned long long>(r.smoothed_lost), static_cast<long long>(r.refits),
      static_cast<long long>(static_cast<std::int64_t>(base + 1) * spec.progress_every),
      static_cast<double>(base_rss) / (1024.0 * 1024.0),
      rss.empty() ? 0.0 : static_cast<double>(rss.back()) / (1024.0 * 1024.0), growth,
      r.ok ? "" : "; FAILED: ", r.problem.c_str());
  return r.ok && r.live_lost + r.smoothed_lost == 0 ? 0 : 1;
}
