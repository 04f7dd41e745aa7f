// Cost of the nearest-pose (exemplar) predictor per gap frame, with default ExemplarOptions, on
// the complete recordings (../shared/data when present, else the bundled ones): per recording,
// one-marker 1 s gaps at seeded places (each on a copy with only that gap), the predictor built
// once per copy (its first predict pays for the neighbour ranking and the local frames, which is
// what the fused fill pays per gap and pseudo gap). Prints the median over gaps of the predict
// time per gap frame, and that of a second predict of the same gap (caches warm).
//
// Usage: markerfill_bench_exemplar [--gaps N]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "bench_data.hpp"
#include "markerfill/engine/exemplar_predictor.hpp"

int main(int argc, char** argv) {
  int gaps = 10;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--gaps") == 0 && i + 1 < argc) {
      gaps = std::max(1, std::atoi(argv[++i]));
    } else {
      std::fprintf(stderr, "usage: %s [--gaps N]\n", argv[0]);
      return 2;
    }
  }
  namespace engine = markerfill::engine;
  std::string source;
  const std::vector<markerfill::bench::Recording> recordings =
      markerfill::bench::load_complete_recordings(source);
  if (recordings.empty()) {
    std::fprintf(stderr, "no complete recording found in %s\n", source.c_str());
    return 1;
  }
  std::printf("exemplar predictor, default options, 1 s one-marker gaps (%s)\n", source.c_str());
  std::printf("%-44s %7s %7s %6s %14s %14s\n", "recording", "frames", "markers", "gaps",
              "us/gap frame", "warm us/frame");
  std::vector<double> all_cold;
  for (const markerfill::bench::Recording& r : recordings) {
    const Eigen::Index T = r.frames_mm.rows();
    const Eigen::Index N = r.frames_mm.cols() / 3;
    const Eigen::Index L = std::max<Eigen::Index>(2, std::lround(r.rate_hz > 0 ? r.rate_hz : 100));
    if (T < 3 * L) continue;
    std::mt19937 rng(7);
    std::uniform_int_distribution<Eigen::Index> pick_start(1, T - L - 1);
    std::uniform_int_distribution<Eigen::Index> pick_marker(0, N - 1);
    std::vector<double> cold;
    std::vector<double> warm;
    for (int g = 0; g < gaps; ++g) {
      engine::FrameMatrix frames = r.frames_mm;
      const engine::Gap gap{pick_marker(rng), pick_start(rng), L};
      frames.block(gap.start_frame, 3 * gap.marker, L, 3).setConstant(std::nan(""));
      const engine::ExemplarPredictor predictor(frames);
      const auto t0 = std::chrono::steady_clock::now();
      const bool served = predictor.predict(gap).has_value();
      const auto t1 = std::chrono::steady_clock::now();
      (void)predictor.predict(gap);
      const auto t2 = std::chrono::steady_clock::now();
      if (!served) continue;
      cold.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count() /
                     static_cast<double>(L));
      warm.push_back(std::chrono::duration<double, std::micro>(t2 - t1).count() /
                     static_cast<double>(L));
    }
    all_cold.insert(all_cold.end(), cold.begin(), cold.end());
    std::printf("%-44s %7ld %7ld %6zu %14.2f %14.2f\n", r.name.c_str(), static_cast<long>(T),
                static_cast<long>(N), cold.size(), markerfill::bench::median(cold),
                markerfill::bench::median(warm));
  }
  std::printf("median over all gaps: %.2f us per gap frame\n", markerfill::bench::median(all_cold));
  return 0;
}
