// Model fit benchmark: the streaming first fit (run_refit on the warm-up frames, as the daemon's
// worker runs it: held-out fit choosing the rank tolerance, final fit, window filtered) and a
// refit from accumulated statistics, on real recordings side by side with 2 % of the samples in
// gaps (the data of markerfill_bench_daemon). Wall time per fit.
//
// Usage: markerfill_bench_fit [--quick] [Google Benchmark flags]
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstring>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "bench_data.hpp"
#include "markerfill/engine/stream_refit.hpp"
#include "markerfill/engine/streaming_filler.hpp"

namespace {

using markerfill::engine::FrameMatrix;
using markerfill::engine::RefitJob;
using markerfill::engine::SharedFrame;
using markerfill::engine::StreamingOptions;
using markerfill::engine::TrainingStats;
using markerfill::engine::Vector;

// The daemon benchmark's rates: 50 markers at 1 000 Hz, more at 240 Hz.
double rate_for(Eigen::Index markers) {
  return markers <= 50 ? 1000.0 : 240.0;
}

const FrameMatrix& frames_for(Eigen::Index markers) {
  static std::map<Eigen::Index, FrameMatrix> cache;
  auto found = cache.find(markers);
  if (found == cache.end()) {
    static std::string source;
    static const std::vector<markerfill::bench::Recording> recordings =
        markerfill::bench::load_complete_recordings(source);
    std::string description;
    const auto frames = static_cast<Eigen::Index>(60.0 * rate_for(markers));
    FrameMatrix m = markerfill::bench::side_by_side(
        recordings, markers, std::min<Eigen::Index>(frames, 20000), description);
    markerfill::bench::punch_gaps(m, 0.02, 7);
    found = cache.emplace(markers, std::move(m)).first;
  }
  return found->second;
}

std::vector<SharedFrame> shared_rows(const FrameMatrix& frames, Eigen::Index begin,
                                     Eigen::Index end) {
  std::vector<SharedFrame> out;
  for (Eigen::Index t = begin; t < end; ++t) {
    out.push_back(std::make_shared<const Vector>(frames.row(t).transpose()));
  }
  return out;
}

// A job as StreamingFiller::launch builds it with the daemon's settings.
RefitJob make_job(Eigen::Index markers, bool first, std::int64_t* snapshot) {
  const FrameMatrix& frames = frames_for(markers);
  const StreamingOptions options = markerfill::engine::streaming_defaults(rate_for(markers), 0.25);
  RefitJob job;
  job.first = first;
  job.model_options = options.model;
  if (first) {  // as StreamingFiller::launch
    job.model_options.em_iterations =
        std::min(job.model_options.em_iterations, options.first_fit_em_iterations);
  }
  job.tolerance_candidates = options.tolerance_candidates;
  const Eigen::Index warmup = options.warmup_frames;
  const Eigen::Index end = first ? warmup : warmup + options.refit_interval_frames;
  job.new_frames = shared_rows(frames, first ? 0 : warmup, end);
  job.window = shared_rows(frames, end - options.lag_frames, end);
  job.window_first_index = end - options.lag_frames;
  job.snapshot_index = end - 1;
  if (!first) {
    auto stats = std::make_shared<TrainingStats>(frames.cols());
    for (Eigen::Index t = 0; t < warmup; ++t) stats->add(frames.row(t).transpose());
    job.stats = std::move(stats);
  }
  if (snapshot != nullptr) *snapshot = end;
  return job;
}

void BM_FirstFit(benchmark::State& state) {
  const Eigen::Index markers = state.range(0);
  int rank = 0;
  for (auto _ : state) {
    state.PauseTiming();
    RefitJob job = make_job(markers, true, nullptr);
    state.ResumeTiming();
    const bool fitted = markerfill::engine::run_refit(job);
    benchmark::DoNotOptimize(fitted);
    if (job.track) rank = static_cast<int>(job.track->model->rank());
  }
  state.counters["rank"] = rank;
  state.counters["warmup_frames"] = static_cast<double>(
      markerfill::engine::streaming_defaults(rate_for(markers), 0.25).warmup_frames);
}

void BM_Refit(benchmark::State& state) {
  const Eigen::Index markers = state.range(0);
  int rank = 0;
  for (auto _ : state) {
    state.PauseTiming();
    RefitJob job = make_job(markers, false, nullptr);
    state.ResumeTiming();
    const bool fitted = markerfill::engine::run_refit(job);
    benchmark::DoNotOptimize(fitted);
    if (job.track) rank = static_cast<int>(job.track->model->rank());
  }
  state.counters["rank"] = rank;
}

}  // namespace

BENCHMARK(BM_FirstFit)
    ->ArgName("markers")
    ->Arg(50)
    ->Arg(200)
    ->Arg(512)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_Refit)
    ->ArgName("markers")
    ->Arg(50)
    ->Arg(200)
    ->Arg(512)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

int main(int argc, char** argv) {
  std::vector<char*> args(argv, argv + argc);
  std::string min_time = "--benchmark_min_time=0.01";
  bool quick = false;
  for (auto it = args.begin(); it != args.end();) {
    if (std::strcmp(*it, "--quick") == 0) {
      quick = true;
      it = args.erase(it);
    } else {
      ++it;
    }
  }
  if (quick) args.push_back(min_time.data());
  int count = static_cast<int>(args.size());
  benchmark::Initialize(&count, args.data());
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
