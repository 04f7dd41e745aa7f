#pragma once

#include <CLI/CLI.hpp>
#include <string>

#include "markerfill/formats/trial.hpp"

namespace markerfill::clients {

struct InfoArgs {
  std::string file;
  std::string units;
};

CLI::App* add_info_command(CLI::App& app, InfoArgs& args);
int run_info_command(const InfoArgs& args);

// Per-marker gap statistics (a gap = a maximal run of frames where the marker is missing).
struct MarkerGaps {
  std::int64_t missing_frames = 0;
  std::int64_t gaps = 0;
  std::int64_t interior_gaps = 0;  // observed on both sides
  std::int64_t longest_gap = 0;
};
MarkerGaps marker_gaps(const engine::FrameMatrix& positions, Eigen::Index marker);

}  // namespace markerfill::clients
