#pragma once

#include <functional>
#include <optional>

#include "markerfill/engine/offline_filler.hpp"
#include "markerfill/engine/streaming_filler.hpp"

namespace markerfill::engine {

// What a caller may say about a stream; everything unset takes the product default. The one
// place where the settings of markerfilld, `markerfill fill --lag` and `markerfill evaluate`
// (stream-*) are built, so the three cannot drift apart.
struct StreamSettings {
  double rate_hz = 0.0;  // 0 = unknown: 120 Hz assumed
  double lag_s = 0.25;   // used when lag_frames is unset
  std::optional<Eigen::Index> lag_frames;
  std::optional<Eigen::Index> warmup_frames;  // default 2 s of frames
  bool refit = true;                          // keep refitting (false: the first model stays)
  // Model settings (tol, rank, sigma_r, training, process noise). max_rank 0 takes the
  // streaming cap (100).
  ModelOptions model;
  // The user fixed the rank rule (tol or rank): no held-out choice of the tolerance.
  bool model_rank_given = false;
  OutputOptions output;
  // Never wait for a refit at its swap frame: postpone the swap instead (see StreamingOptions).
  bool never_block = false;
};

[[nodiscard]] StreamingOptions stream_settings(const StreamSettings& settings);

// Called after each pushed frame: frames done, total frames.
using StreamProgress = std::function<void(Eigen::Index done, Eigen::Index total)>;

// The streaming computation over a whole trial, collected into a FillResult (the smoothed
// topic, frame for frame what markerfilld publishes with the same options). No I/O.
FillResult fill_streaming(const FrameMatrix& frames, const StreamingOptions& options,
                          FillReport* report = nullptr, const StreamProgress& progress = {},
                          RefitLauncher launcher = {});

}  // namespace markerfill::engine
