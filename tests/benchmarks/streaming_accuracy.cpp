// Streaming accuracy harness (issue 7, streaming targets). Two sets of gaps, 2 markers hidden
// over the same interval, 8 seeded gaps per length:
//   early: starting 2.5 s into the session — the smoothed stream vs offline linear
//          interpolation of the same gaps (target: stream <= linear);
//   late:  starting >= 20 s into the session — the smoothed stream vs offline `markerfill
//          fill` (target: stream <= 1.3 x offline).
// The stream is markerfilld's computation with default settings (engine::stream_settings,
// lag 0.25 s), run over the frames up to the gap end + lag (it is causal, so the smoothed
// output of those frames is what the whole session gives). Also prints the per-axis coverage
// of the stream's 1σ and 2σ on the hidden samples.
//
// Usage: markerfill_bench_streaming_accuracy [--repeats N] [--gaps 0.5,1] [--phase early|late]
//          [--variant default|relational|subspace] [--detail] FILE...
// --variant relational: no model (the causal relational fill alone); subspace: the subspace
// alone where it has an estimate (StreamingOptions::fuse_relational = false). --detail splits
// the error into samples published before the frame where the gap closes entered the lag window
// (blind) and after (ahead), and by predictor.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "markerfill/engine/baselines/linear.hpp"
#include "markerfill/engine/offline_filler.hpp"
#include "markerfill/engine/streaming_fill.hpp"
#include "markerfill/formats/trial_io.hpp"

namespace {

namespace engine = markerfill::engine;
using engine::FrameMatrix;

struct Errors {
  double stream = 0, reference = 0;
  long samples = 0;
  long axes = 0, within_1sd = 0, within_2sd = 0;
  // --detail: split by whether the frame where the gap closes is inside the lag window when
  // the sample is published (ahead) or not (blind), and by predictor bits.
  double blind = 0, ahead = 0, blind_ref = 0, ahead_ref = 0;
  long blind_n = 0, ahead_n = 0;
  double by_pred[32] = {};
  long by_pred_n[32] = {};
};

int g_variant = 0;  // 0 default, 1 relational only, 2 subspace only (published streaming)

enum class Phase { early, late };

Errors run_file(const FrameMatrix& truth, double rate, double gap_s, int repeats, Phase phase) {
  const Eigen::Index T = truth.rows();
  const Eigen::Index N = truth.cols() / 3;
  const Eigen::Index gap = std::lround(gap_s * rate);
  const engine::StreamingOptions options = [&] {
    engine::StreamSettings settings;
    settings.rate_hz = rate;
    engine::StreamingOptions o = engine::stream_settings(settings);
    if (g_variant == 1) o.warmup_frames = 1 << 30;
    if (g_variant == 2) o.fuse_relational = false;
    return o;
  }();
  const Eigen::Index lag = options.lag_frames;
  const Eigen::Index early_start = std::lround(2.5 * rate);
  const Eigen::Index late_earliest = std::lround(20.0 * rate);
  Errors e;
  const Eigen::Index earliest = phase == Phase::early ? early_start : late_earliest;
  if (T < earliest + gap + lag + 2) return e;
  std::mt19937 rng(1);
  for (int rep = 0; rep < repeats; ++rep) {
    FrameMatrix y = truth;
    std::vector<std::pair<Eigen::Index, Eigen::Index>> hidden;
    std::uniform_int_distribution<Eigen::Index> pick_marker(0, N - 1);
    // `earliest`, not late_earliest: the range is non-empty in both phases (checked above).
    std::uniform_int_distribution<Eigen::Index> pick_start(earliest, T - gap - lag - 2);
    const Eigen::Index start = phase == Phase::early ? early_start : pick_start(rng);
    std::vector<Eigen::Index> chosen;
    for (int attempt = 0; attempt < 50 && chosen.size() < 2; ++attempt) {
      const Eigen::Index m = pick_marker(rng);
      bool observed = std::find(chosen.begin(), chosen.end(), m) == chosen.end();
      for (Eigen::Index t = start - 1; t <= start + gap && observed; ++t) {
        observed = engine::marker_observed(y, t, m);
      }
      if (observed) chosen.push_back(m);
    }
    for (Eigen::Index m : chosen) {
      for (Eigen::Index t = start; t < start + gap; ++t) {
        y.row(t).segment(3 * m, 3).setConstant(std::nan(""));
        hidden.emplace_back(t, m);
      }
    }
    const Eigen::Index cut = std::min(T, start + gap + lag + 2);
    const FrameMatrix prefix = y.topRows(cut);
    const engine::FillResult stream = engine::fill_streaming(prefix, options);
    const FrameMatrix reference = phase == Phase::early
                                      ? engine::baselines::fill_linear(y)
                                      : engine::fill_offline(y, engine::FillOptions{}).positions;
    for (const auto& [t, m] : hidden) {
      const Eigen::RowVector3d ref = truth.row(t).segment(3 * m, 3);
      const Eigen::RowVector3d got = stream.positions.row(t).segment(3 * m, 3);
      const double es = (got - ref).norm();
      const double er = (reference.row(t).segment(3 * m, 3) - ref).norm();
      e.stream += es;
      e.reference += er;
      if (t + lag >= start + gap) {
        e.ahead += es;
        e.ahead_ref += er;
        ++e.ahead_n;
      } else {
        e.blind += es;
        e.blind_ref += er;
        ++e.blind_n;
      }
      if (!stream.predictors.empty()) {
        const unsigned bits = stream.predictors[static_cast<std::size_t>(t * N + m)] & 31u;
        e.by_pred[bits] += es;
        ++e.by_pred_n[bits];
      }
      ++e.samples;
      const double sd = stream.sd(t, m);
      if (std::isfinite(sd)) {
        for (int a = 0; a < 3; ++a) {
          const double err = std::abs(got(a) - ref(a));
          ++e.axes;
          e.within_1sd += err <= sd;
          e.within_2sd += err <= 2.0 * sd;
        }
      }
    }
  }
  return e;
}

}  // namespace

int main(int argc, char** argv) {
  int repeats = 8;
  bool detail = false;
  std::string only_phase;
  std::vector<double> gaps{0.5, 1.0};
  std::vector<std::string> files;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--phase" && i + 1 < argc) {
      only_phase = argv[++i];
    } else if (a == "--detail") {
      detail = true;
    } else if (a == "--variant" && i + 1 < argc) {
      const std::string v = argv[++i];
      g_variant = v == "relational" ? 1 : v == "subspace" ? 2 : 0;
    } else if (a == "--repeats" && i + 1 < argc) {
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
    std::fprintf(stderr, "usage: %s [--repeats N] [--gaps 0.5,1] FILE...\n", argv[0]);
    return 2;
  }
  std::printf("%-42s %-5s %5s %8s %8s %-8s %6s %6s %6s\n", "file", "phase", "gap_s", "stream",
              "ref", "ref", "ratio", "cov1", "cov2");
  for (const std::string& path : files) {
    markerfill::formats::Result<markerfill::formats::Trial> read =
        markerfill::formats::read_trial(path);
    if (!read) {
      std::fprintf(stderr, "%s\n", read.error().message.c_str());
      return 1;
    }
    const markerfill::formats::Trial& trial = read.value();
    const double mm = markerfill::formats::millimetres_per_unit(trial.units).value_or(1.0);
    const FrameMatrix truth = trial.positions * mm;
    const std::string name = path.substr(path.find_last_of('/') + 1);
    for (const Phase phase : {Phase::early, Phase::late}) {
      const char* phase_name = phase == Phase::early ? "early" : "late";
      const char* reference = phase == Phase::early ? "linear" : "offline";
      if (!only_phase.empty() && only_phase != phase_name) continue;
      for (double g : gaps) {
        const Errors e = run_file(truth, trial.rate_hz, g, repeats, phase);
        if (e.samples == 0) {
          std::printf("%-42s %-5s %5.2f   skipped (trial too short)\n", name.c_str(), phase_name,
                      g);
          continue;
        }
        const double n = static_cast<double>(e.samples);
        const double axes = static_cast<double>(std::max<long>(e.axes, 1));
        std::printf("%-42s %-5s %5.2f %8.2f %8.2f %-8s %6.2f %6.1f %6.1f\n", name.c_str(),
                    phase_name, g, e.stream / n, e.reference / n, reference, e.stream / e.reference,
                    100.0 * static_cast<double>(e.within_1sd) / axes,
                    100.0 * static_cast<double>(e.within_2sd) / axes);
        if (detail) {
          std::printf("    blind %ld: %.2f vs %.2f   ahead %ld: %.2f vs %.2f  |", e.blind_n,
                      e.blind / std::max(1.0, static_cast<double>(e.blind_n)),
                      e.blind_ref / std::max(1.0, static_cast<double>(e.blind_n)), e.ahead_n,
                      e.ahead / std::max(1.0, static_cast<double>(e.ahead_n)),
                      e.ahead_ref / std::max(1.0, static_cast<double>(e.ahead_n)));
          for (int b = 0; b < 32; ++b) {
            if (e.by_pred_n[b] == 0) continue;
            std::printf(" %s:%ld %.2f",
                        engine::predictor_names(static_cast<std::uint8_t>(b)).c_str(),
                        e.by_pred_n[b], e.by_pred[b] / static_cast<double>(e.by_pred_n[b]));
          }
          std::printf("\n");
        }
      }
    }
  }
  return 0;
}
