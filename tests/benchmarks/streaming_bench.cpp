// Engine step benchmark: StreamingFiller::push (forward filter + fixed-lag smoother) on real
// marker sets, at 120 Hz settings. Run with --quick for a short smoke run; by default every
// benchmark is repeated 5 times and only the aggregates (median, mean, stddev) are printed.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "bench_data.hpp"
#include "markerfill/engine/streaming_filler.hpp"

namespace {

using markerfill::engine::FrameMatrix;
using markerfill::engine::StreamFrame;
using markerfill::engine::StreamingFiller;
using markerfill::engine::StreamingOptions;

constexpr double rate_hz = 120.0;
constexpr Eigen::Index stream_frames = 3600;  // 30 s at 120 Hz, pushed in a loop
constexpr Eigen::Index gap_frames = 120;      // 1 s occlusions of the "missing" case

const std::vector<markerfill::bench::Recording>& recordings() {
  static std::string source;
  static const std::vector<markerfill::bench::Recording> loaded =
      markerfill::bench::load_complete_recordings(source);
  return loaded;
}

// The marker set for a marker count, with or without two markers occluded in long gaps
// (1 s missing, 1 s seen, alternating, from the end of the warm-up on).
const FrameMatrix& stream_for(Eigen::Index markers, bool missing, std::string* description) {
  static std::map<std::pair<Eigen::Index, bool>, FrameMatrix> cache;
  static std::map<Eigen::Index, std::string> descriptions;
  const auto key = std::make_pair(markers, missing);
  auto found = cache.find(key);
  if (found == cache.end()) {
    std::string text;
    FrameMatrix frames =
        markerfill::bench::side_by_side(recordings(), markers, stream_frames, text);
    descriptions[markers] = text;
    if (missing) {
      const Eigen::Index warmup =
          markerfill::engine::streaming_defaults(rate_hz, 0.0).warmup_frames;
      for (Eigen::Index t = warmup; t < stream_frames; ++t) {
        if (((t - warmup) / gap_frames) % 2 == 0) {
          frames.block(t, 0, 1, 6).setConstant(std::numeric_limits<double>::quiet_NaN());
        }
      }
    }
    found = cache.emplace(key, std::move(frames)).first;
  }
  if (description != nullptr) *description = descriptions[markers];
  return found->second;
}

// Args: markers, rank (0 = the tol rule), lag frames, missing (0/1), refits as the daemon (0/1).
void BM_StreamingPush(benchmark::State& state) {
  const Eigen::Index markers = state.range(0);
  const Eigen::Index rank = state.range(1);
  const Eigen::Index lag = state.range(2);
  const bool missing = state.range(3) != 0;
  const bool refit = state.range(4) != 0;
  const FrameMatrix& frames = stream_for(markers, missing, nullptr);

  StreamingOptions options =
      markerfill::engine::streaming_defaults(rate_hz, static_cast<double>(lag) / rate_hz);
  if (rank > 0) options.model.rank = rank;
  if (!refit) options.refit_interval_frames = 0;
  StreamingFiller filler(frames.cols(), options);
  std::vector<StreamFrame> smoothed;
  // Prime past the warm-up, the first model's arrival and the smoother window so every timed
  // push is a steady step.
  Eigen::Index t = 0;
  Eigen::Index after_model = 0;
  for (; t < stream_frames && after_model <= lag; ++t) {
    filler.push(frames.row(t).transpose(), smoothed);
    smoothed.clear();
    if (filler.model()) ++after_model;
  }
  for (auto _ : state) {
    StreamFrame live = filler.push(frames.row(t).transpose(), smoothed);
    benchmark::DoNotOptimize(live.positions.data());
    benchmark::DoNotOptimize(smoothed.data());
    smoothed.clear();
    if (++t == stream_frames) t = options.warmup_frames + options.first_fit_delay_frames;
  }
  state.counters["frames/s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["rank"] = filler.model() ? static_cast<double>(filler.model()->rank()) : 0.0;
  state.counters["markers"] = static_cast<double>(markers);
}

void streaming_grid(benchmark::internal::Benchmark* b) {
  b->ArgNames({"markers", "rank", "lag", "missing", "refit"});
  for (const long markers : {20L, 50L, 100L, 200L}) {
    for (const long rank : {0L, 10L, 30L}) {
      for (const long lag : {0L, 30L}) {  // 0 and 0.25 s at 120 Hz
        for (const long missing : {0L, 1L}) b->Args({markers, rank, lag, missing, 0});
      }
    }
  }
  // A lag of 0.25 s at 1 000 Hz (250 frames): long against the rank, the smoother composes.
  for (const long markers : {50L, 200L}) {
    for (const long rank : {10L, 30L}) b->Args({markers, rank, 250, 1, 0});
  }
  // The daemon's full configuration: refits every 0.25 s, computed inline here.
  for (const long markers : {20L, 50L, 100L, 200L}) b->Args({markers, 0, 30, 1, 1});
}

BENCHMARK(BM_StreamingPush)->Apply(streaming_grid)->Unit(benchmark::kMicrosecond);

bool has_flag(int argc, char** argv, const char* prefix) {
  for (int i = 1; i < argc; ++i) {
    if (std::strncmp(argv[i], prefix, std::strlen(prefix)) == 0) return true;
  }
  return false;
}

}  // namespace

int main(int argc, char** argv) {
  // --quick: one short run of each benchmark (CI smoke). Otherwise defaults to 5 repetitions
  // with aggregates only, so the figures to quote are the medians.
  std::vector<char*> args;
  bool quick = false;
  for (int i = 0; i < argc; ++i) {
    if (std::strcmp(argv[i], "--quick") == 0) {
      quick = true;
    } else {
      args.push_back(argv[i]);
    }
  }
  static char min_time_quick[] = "--benchmark_min_time=0.01";
  static char min_time[] = "--benchmark_min_time=0.2";
  static char repetitions[] = "--benchmark_repetitions=5";
  static char aggregates[] = "--benchmark_report_aggregates_only=true";
  const int given = static_cast<int>(args.size());
  if (!has_flag(given, args.data(), "--benchmark_min_time")) {
    args.push_back(quick ? min_time_quick : min_time);
  }
  if (!quick && !has_flag(given, args.data(), "--benchmark_repetitions")) {
    args.push_back(repetitions);
    args.push_back(aggregates);
  }
  int count = static_cast<int>(args.size());
  args.push_back(nullptr);

  std::string source;
  const std::vector<markerfill::bench::Recording> loaded =
      markerfill::bench::load_complete_recordings(source);
  benchmark::AddCustomContext("data_dir", source);
  benchmark::AddCustomContext("stream",
                              "120 Hz settings (streaming_defaults(120, lag)); frames looped "
                              "after the 2 s warm-up; missing=1: 2 markers occluded 1 s "
                              "of every 2 s; rank 0 = tol rule 0.0025");
  for (const long markers : {20L, 50L, 100L, 200L}) {
    std::string description;
    stream_for(markers, false, &description);
    benchmark::AddCustomContext("markers_" + std::to_string(markers), description);
  }
  benchmark::Initialize(&count, args.data());
  if (benchmark::ReportUnrecognizedArguments(count, args.data())) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
