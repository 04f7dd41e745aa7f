#pragma once

#include <CLI/CLI.hpp>
#include <optional>
#include <string>

#include "stream_support.hpp"

namespace markerfill::clients {

struct BridgeOscArgs {
  std::string endpoint;  // the daemon's output (PUB)
  std::string stream;
  std::string to;                      // udp://HOST:PORT of the OSC receiver
  bool live = false;                   // the causal filter's frames instead of the smoothed ones
  std::string prefix = "/markerfill";  // address prefix
  std::optional<long> max_frames;      // stop after this many bundles (tests)
  double status_period_s = 10.0;
  bool quiet = false;
  CurveClientArgs curve;
};

CLI::App* add_bridge_osc_command(CLI::App& bridge, BridgeOscArgs& args);

// Subscribes to one stream of markerfilld and sends each frame as one OSC bundle (timetag =
// capture time) with a message per marker: <prefix>/<stream>/<label> x y z state sd, and a
// <prefix>/<stream>/frame message (source frame, sequence). Exit codes as main().
int run_bridge_osc_command(const BridgeOscArgs& args);

}  // namespace markerfill::clients
