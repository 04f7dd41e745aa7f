#pragma once

#include <CLI/CLI.hpp>
#include <optional>
#include <string>

#include "stream_support.hpp"

namespace markerfill::clients {

struct BridgeQtmArgs {
  std::string host;      // QTM's machine
  int port = 22222;      // QTM's base port; the little-endian RT port is port + 1
  std::string endpoint;  // the daemon's PULL input
  std::string stream;
  std::string component = "3d";    // 3d | 3dres
  std::optional<double> rate_hz;   // default: General/Frequency of the parameters
  double metadata_period_s = 1.0;  // Metadata is re-sent this often
  double status_period_s = 10.0;   // status line on stderr this often (0 = only at exit)
  long timeout_ms = 5000;          // each answer from QTM and the first daemon send
  double max_backoff_s = 8.0;      // reconnect waits double from 0.25 s up to this
  std::optional<long> max_frames;  // stop after this many frames (tests)
  bool quiet = false;
  CurveClientArgs curve;
};

CLI::App* add_bridge_qtm_command(CLI::App& bridge, BridgeQtmArgs& args);

// Connects to Qualisys Track Manager's RT server (or `markerfill serve qtm`), reads the 3D
// labels and frequency, streams 3D frames to markerfilld; reconnects with back-off. Runs until
// interrupted; exit codes as main().
int run_bridge_qtm_command(const BridgeQtmArgs& args);

}  // namespace markerfill::clients
