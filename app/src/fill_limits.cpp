#include "markerfill/app/fill_limits.hpp"

#include <cstdio>
#include <vector>

namespace markerfill::app {

double estimate_fill_bytes(std::int64_t frames, std::int64_t markers, bool pairwise_fit) {
  const double d = 3.0 * static_cast<double>(markers);
  const double t = static_cast<double>(frames);
  const double fits = pairwise_fit ? 18.0 : 14.0;
  const double frame_buffers = pairwise_fit ? 18.0 : 9.0;
  return 8.0 * (fits * d * d + frame_buffers * t * d) + 12.0 * 1024.0 * 1024.0;
}

bool fit_uses_pairwise_moments(const engine::FrameMatrix& frames,
                               const engine::ModelOptions& options) {
  if (options.training == engine::TrainingFrames::complete_only) return false;
  if (options.training == engine::TrainingFrames::all_frames) return true;
  const Eigen::Index T = frames.rows();
  const Eigen::Index N = frames.cols() / 3;
  std::vector<std::int64_t> seen(static_cast<std::size_t>(N), 0);
  for (Eigen::Index t = 0; t < T; ++t) {
    for (Eigen::Index k = 0; k < N; ++k)
      seen[static_cast<std::size_t>(k)] += engine::marker_observed(frames, t, k);
  }
  const std::int64_t minimum = std::max<std::int64_t>(options.min_marker_observations, 1);
  std::int64_t complete = 0;
  for (Eigen::Index t = 0; t < T; ++t) {
    bool all = true;
    for (Eigen::Index k = 0; k < N && all; ++k) {
      if (seen[static_cast<std::size_t>(k)] >= minimum) all = engine::marker_observed(frames, t, k);
    }
    complete += all;
  }
  return !(complete >= options.min_complete_frames &&
           static_cast<double>(complete) >= options.min_complete_fraction * static_cast<double>(T));
}

Expected<void, Error> check_fill_size(std::int64_t frames, std::int64_t markers, bool pairwise_fit,
                                      double max_memory_gib) {
  if (max_memory_gib <= 0.0) return {};
  const double gib =
      estimate_fill_bytes(frames, markers, pairwise_fit) / (1024.0 * 1024.0 * 1024.0);
  if (gib <= max_memory_gib) return {};
  char line[256];
  std::snprintf(line, sizeof line,
                "%lld frames x %lld markers needs about %.1f GiB, above the %.1f GiB cap "
                "(raise it with --max-memory-gib, 0 = no cap)",
                static_cast<long long>(frames), static_cast<long long>(markers), gib,
                max_memory_gib);
  return Error{std::string(line)};
}

}  // namespace markerfill::app
