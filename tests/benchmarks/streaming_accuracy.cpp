// Streaming accuracy harness (issue: "the model must keep learning"): on gaps that start once
// the model has seen at least 10 s of the session, compares the smoothed stream (the daemon's
// settings, lag 0.25 s) with the offline smoother (`markerfill fill`) and with offline linear
// interpolation of the same gaps. Prints one line per file and gap length.
//
// Usage: markerfill_bench_streaming_accuracy [--repeats N] [--gaps 0.25,1] FILE...
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "markerfill/engine/baselines/linear.hpp"
#include "markerfill/engine/offline_filler.hpp"
#include "markerfill/engine/streaming_filler.hpp"
#include "markerfill/formats/trial_io.hpp"

namespace {

using markerfill::engine::FrameMatrix;

struct Errors {
  double stream = 0, offline = 0, linear = 0;
  long samples = 0;
};

Errors run_file(const FrameMatrix& truth, double rate, double gap_s, int repeats) {
  namespace engine = markerfill::engine;
  const Eigen::Index T = truth.rows();
  const Eigen::Index N = truth.cols() / 3;
  const Eigen::Index gap = std::lround(gap_s * rate);
  const Eigen::Index lag = std::lround(0.25 * rate);
  const Eigen::Index earliest = std::lround(10.0 * rate);
  Errors e;
  if (T < earliest + gap + lag + 2) return e;
  std::mt19937 rng(1);
  for (int rep = 0; rep < repeats; ++rep) {
    FrameMatrix y = truth;
    std::vector<std::pair<Eigen::Index, Eigen::Index>> hidden;
    std::uniform_int_distribution<Eigen::Index> pick_marker(0, N - 1);
    std::uniform_int_distribution<Eigen::Index> pick_start(earliest, T - gap - lag - 2);
    const Eigen::Index start = pick_start(rng);
    for (int h = 0; h < 2; ++h) {  // two markers over the same interval
      const Eigen::Index m = pick_marker(rng);
      bool observed = true;
      for (Eigen::Index t = start - 1; t <= start + gap; ++t) {
        observed = observed && engine::marker_observed(y, t, m);
      }
      if (!observed) continue;
      for (Eigen::Index t = start; t < start + gap; ++t) {
        y.row(t).segment(3 * m, 3).setConstant(std::nan(""));
        hidden.emplace_back(t, m);
      }
    }
    engine::StreamingFiller filler(y.cols(), engine::streaming_defaults(rate, 0.25));
    std::vector<engine::StreamFrame> smoothed;
    for (Eigen::Index t = 0; t < T; ++t) filler.push(y.row(t).transpose(), smoothed);
    filler.flush(smoothed);
    FrameMatrix stream(T, y.cols());
    for (const engine::StreamFrame& f : smoothed) stream.row(f.index) = f.positions.transpose();
    const FrameMatrix offline = engine::fill_offline(y, engine::FillOptions{}).positions;
    const FrameMatrix linear = engine::baselines::fill_linear(y);
    for (const auto& [t, m] : hidden) {
      const Eigen::RowVector3d ref = truth.row(t).segment(3 * m, 3);
      e.stream += (stream.row(t).segment(3 * m, 3) - ref).norm();
      e.offline += (offline.row(t).segment(3 * m, 3) - ref).norm();
      e.linear += (linear.row(t).segment(3 * m, 3) - ref).norm();
      ++e.samples;
    }
  }
  return e;
}

}  // namespace

int main(int argc, char** argv) {
  int repeats = 8;
  std::vector<double> gaps{0.25, 1.0};
  std::vector<std::string> files;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--repeats" && i + 1 < argc) {
      repeats = std::atoi(argv[++i]);
    } else if (a == "--gaps" && i + 1 < argc) {
      gaps.clear();
      std::string list = argv[++i];
      for (std::size_t p = 0; p < list.size();) {
        const std::size_t q = list.find(',', p);
        gaps.push_back(std::atof(list.substr(p, q - p).c_str()));
        p = q == std::string::npos ? list.size() : q + 1;
      }
    } else {
      files.push_back(a);
    }
  }
  if (files.empty()) {
    std::fprintf(stderr, "usage: %s [--repeats N] [--gaps 0.25,1] FILE...\n", argv[0]);
    return 2;
  }
  std::printf("%-44s %6s %9s %9s %9s %8s %8s\n", "file", "gap_s", "stream", "offline", "linear",
              "str/off", "str/lin");
  for (const std::string& path : files) {
    markerfill::formats::Result<markerfill::formats::Trial> read = markerfill::formats::read_trial(path);
    if (!read) {
      std::fprintf(stderr, "%s\n", read.error().message.c_str());
      return 1;
    }
    const markerfill::formats::Trial& trial = read.value();
    const double mm = markerfill::formats::millimetres_per_unit(trial.units).value_or(1.0);
    const FrameMatrix truth = trial.positions * mm;
    for (double g : gaps) {
      const Errors e = run_file(truth, trial.rate_hz, g, repeats);
      const std::string name = path.substr(path.find_last_of('/') + 1);
      if (e.samples == 0) {
        std::printf("%-44s %6.2f   skipped (trial shorter than 10 s + gap)\n", name.c_str(), g);
        continue;
      }
      const double n = static_cast<double>(e.samples);
      std::printf("%-44s %6.2f %9.2f %9.2f %9.2f %8.2f %8.2f\n", name.c_str(), g, e.stream / n,
                  e.offline / n, e.linear / n, e.stream / e.offline, e.stream / e.linear);
    }
  }
  return 0;
}
