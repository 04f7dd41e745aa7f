#pragma once

#include <CLI/CLI.hpp>
#include <string>

#include "stream_support.hpp"

namespace markerfill::clients {

struct ViewArgs {
  std::string input;                    // a file to inspect (C3D / TRC / CSV), or
  std::string endpoint;                 // the daemon's output endpoint to watch live
  std::string stream;                   // live: default the stream that is sending frames
  std::string topic = "smoothed";       // live | smoothed
  std::string http = "127.0.0.1:8080";  // address:port of the page (port 0 = ephemeral)
  std::string web_root;                 // default: the source tree's clients/web
  std::string units;                    // length unit of files that state none (CSV); default mm
  double max_rate_hz = 60.0;            // frames per second sent to the browser, 1..60
  CurveClientArgs curve;                // live: CURVE keys when the daemon runs with CURVE
};

CLI::App* add_view_command(CLI::App& app, ViewArgs& args);

// Serves the 3D page until SIGINT / SIGTERM. Exit codes as main(): 0, 1 (file unreadable,
// web root incomplete, HTTP port unavailable), 2 (usage).
int run_view_command(const ViewArgs& args);

}  // namespace markerfill::clients
