// Offline fill of a long trial (a real recording looped to >= 60 000 frames, with 2 markers
// hidden for 1 s of every 5 s): wall time per fill (median of --runs) and peak resident memory
// (getrusage ru_maxrss, a high-water mark: read before and after the fills).
//
// Usage: markerfill_bench_offline [--quick] [--frames N] [--runs R]
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "bench_data.hpp"
#include "markerfill/engine/offline_filler.hpp"

namespace {

double peak_rss_mib() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // Linux: kilobytes
}

}  // namespace

int main(int argc, char** argv) {
  long target_frames = 60000;
  int runs = 3;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--quick") == 0) {
      target_frames = 12000;
      runs = 1;
    } else if (std::strcmp(argv[i], "--frames") == 0 && i + 1 < argc) {
      target_frames = std::max(100L, std::atol(argv[++i]));
    } else if (std::strcmp(argv[i], "--runs") == 0 && i + 1 < argc) {
      runs = std::max(1, std::atoi(argv[++i]));
    } else {
      std::fprintf(stderr, "usage: %s [--quick] [--frames N] [--runs R]\n", argv[0]);
      return 2;
    }
  }
  std::string source;
  const std::vector<markerfill::bench::Recording> recordings =
      markerfill::bench::load_complete_recordings(source);
  if (recordings.empty()) {
    std::fprintf(stderr, "no complete recording found in %s\n", source.c_str());
    return 1;
  }
  const markerfill::bench::Recording& recording = recordings.front();
  const double rate_hz = recording.rate_hz > 0.0 ? recording.rate_hz : 120.0;
  markerfill::engine::FrameMatrix frames = markerfill::bench::looped(recording, target_frames);
  const Eigen::Index T = frames.rows();
  const Eigen::Index N = frames.cols() / 3;
  const Eigen::Index second = std::max<Eigen::Index>(1, std::lround(rate_hz));
  std::int64_t hidden = 0;
  for (Eigen::Index k = 0; (k + 1) * 5 * second <= T; ++k) {
    const Eigen::Index start = k * 5 * second + 2 * second;
    for (const Eigen::Index m : {(7 * k) % N, (7 * k + 3) % N}) {
      frames.block(start, 3 * m, second, 3).setConstant(std::numeric_limits<double>::quiet_NaN());
      hidden += second;
    }
  }

  // Default settings, with the engine's independent tasks on threads as the CLI runs them.
  markerfill::engine::FillOptions options;
  options.run_tasks = [](const std::vector<std::function<void()>>& tasks) {
    std::vector<std::thread> threads;
    for (std::size_t i = 1; i < tasks.size(); ++i) threads.emplace_back(tasks[i]);
    if (!tasks.empty()) tasks.front()();
    for (std::thread& thread : threads) thread.join();
  };
  const double rss_before = peak_rss_mib();
  std::vector<double> seconds;
  markerfill::engine::FillReport report;
  for (int r = 0; r < runs; ++r) {
    const auto start = std::chrono::steady_clock::now();
    const markerfill::engine::FillResult result =
        markerfill::engine::fill_offline(frames, options, &report);
    seconds.push_back(
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    if (result.frame_count() != T) return 1;
  }
  const double rss_after = peak_rss_mib();
  const double wall = markerfill::bench::median(seconds);
  std::printf("offline fill (fill_offline, default FillOptions, tasks on 2 threads)\n");
  std::printf("  data            %s/%s looped to %lld frames, %lld markers, %.0f Hz\n",
              source.c_str(), recording.name.c_str(), static_cast<long long>(T),
              static_cast<long long>(N), rate_hz);
  std::printf("  hidden          %lld samples (2 markers, 1 s of every 5 s)\n",
              static_cast<long long>(hidden));
  std::printf("  model           rank %lld (%s)\n",
              static_cast<long long>(report.model ? report.model->rank() : 0),
              report.model ? report.model->training_source.c_str() : "no model");
  std::printf("  filled          %lld samples\n", static_cast<long long>(report.filled_samples));
  std::printf("  wall time       %.3f s median of %d (min %.3f, max %.3f); %.0f frames/s\n", wall,
              runs, *std::min_element(seconds.begin(), seconds.end()),
              *std::max_element(seconds.begin(), seconds.end()), static_cast<double>(T) / wall);
  std::printf("  peak RSS        %.1f MiB (%.1f MiB before the fills: input + libraries)\n",
              rss_after, rss_before);
  std::printf("  input matrix    %.1f MiB\n",
              static_cast<double>(frames.size()) * sizeof(double) / (1024.0 * 1024.0));
  return 0;
}
