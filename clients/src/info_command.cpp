#include "info_command.hpp"

#include <cstdio>

#include "markerfill/formats/trial_io.hpp"

namespace markerfill::clients {

CLI::App* add_info_command(CLI::App& app, InfoArgs& args) {
  CLI::App* info = app.add_subcommand(
      "info", "Show frames, markers, rate, units, missing data and gaps of a recording.");
  info->add_option("file", args.file, "Recording (.c3d, .trc, .csv)")->required();
  info->add_option("--units", args.units, "Length unit for files that do not state one (CSV)");
  return info;
}

MarkerGaps marker_gaps(const engine::FrameMatrix& positions, Eigen::Index marker) {
  MarkerGaps g;
  const Eigen::Index T = positions.rows();
  Eigen::Index t = 0;
  while (t < T) {
    if (engine::marker_observed(positions, t, marker)) {
      ++t;
      continue;
    }
    const Eigen::Index start = t;
    while (t < T && !engine::marker_observed(positions, t, marker)) ++t;
    const std::int64_t length = t - start;
    g.missing_frames += length;
    ++g.gaps;
    g.interior_gaps += start > 0 && t < T;
    g.longest_gap = std::max(g.longest_gap, length);
  }
  return g;
}

int run_info_command(const InfoArgs& args) {
  formats::ReadOptions options;
  options.fallback_units = args.units;
  formats::Result<formats::Trial> read = formats::read_trial(args.file, options);
  if (!read) {
    std::fprintf(stderr, "markerfill info: %s\n", read.error().message.c_str());
    return 1;
  }
  const formats::Trial& trial = read.value();
  const Eigen::Index T = trial.frame_count();
  const Eigen::Index N = trial.marker_count();
  std::int64_t complete = 0;
  std::int64_t missing = 0;
  for (Eigen::Index t = 0; t < T; ++t) {
    bool all = true;
    for (Eigen::Index k = 0; k < N; ++k) {
      const bool seen = engine::marker_observed(trial.positions, t, k);
      all = all && seen;
      missing += !seen;
    }
    complete += all;
  }
  const double samples = static_cast<double>(std::max<Eigen::Index>(1, T * N));
  std::printf("file            %s\n", args.file.c_str());
  std::printf("format          %s\n", trial.source_format.c_str());
  std::printf("frames          %lld (first frame %lld)\n", static_cast<long long>(T),
              static_cast<long long>(trial.first_frame));
  std::printf("markers         %lld\n", static_cast<long long>(N));
  if (trial.rate_hz > 0) {
    std::printf("rate            %g Hz (%.3f s)\n", trial.rate_hz,
                static_cast<double>(T) / trial.rate_hz);
  } else {
    std::printf("rate            unknown\n");
  }
  std::printf("units           %s\n", trial.units.empty() ? "unknown" : trial.units.c_str());
  std::printf("missing         %.3f%% (%lld samples)\n",
              100.0 * static_cast<double>(missing) / samples, static_cast<long long>(missing));
  std::printf("complete frames %lld\n", static_cast<long long>(complete));
  std::int64_t gaps = 0;
  std::int64_t longest = 0;
  std::int64_t never = 0;
  std::vector<MarkerGaps> per_marker;
  for (Eigen::Index k = 0; k < N; ++k) {
    per_marker.push_back(marker_gaps(trial.positions, k));
    gaps += per_marker.back().gaps;
    longest = std::max(longest, per_marker.back().longest_gap);
    never += per_marker.back().missing_frames == T;
  }
  std::printf("gaps            %lld (longest %lld frames), markers never seen %lld\n",
              static_cast<long long>(gaps), static_cast<long long>(longest),
              static_cast<long long>(never));
  std::printf("\n%-28s %9s %6s %9s %8s\n", "marker", "missing%", "gaps", "interior", "longest");
  for (Eigen::Index k = 0; k < N; ++k) {
    const MarkerGaps& g = per_marker[static_cast<std::size_t>(k)];
    std::printf(
        "%-28s %9.2f %6lld %9lld %8lld\n", trial.labels[static_cast<std::size_t>(k)].c_str(),
        T > 0 ? 100.0 * static_cast<double>(g.missing_frames) / static_cast<double>(T) : 0.0,
        static_cast<long long>(g.gaps), static_cast<long long>(g.interior_gaps),
        static_cast<long long>(g.longest_gap));
  }
  return 0;
}

}  // namespace markerfill::clients
