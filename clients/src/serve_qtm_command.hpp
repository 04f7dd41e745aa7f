#pragma once

#include <CLI/CLI.hpp>
#include <cstdint>
#include <string>

#include "stream_support.hpp"

namespace markerfill::clients {

struct ServeQtmArgs {
  std::string endpoint;  // the daemon's output (PUB)
  std::string stream;
  std::string bind = "0.0.0.0";
  int port = 22223;   // the little-endian RT port clients connect to (QTM base + 1)
  bool live = false;  // the causal filter's frames instead of the smoothed ones
  std::string axis_upwards = "+Z";
  int queue_frames = 240;  // per client: frames waiting to be written before new ones drop
  int max_clients = 32;
  double status_period_s = 10.0;
  bool quiet = false;
  CurveClientArgs curve;
};

CLI::App* add_serve_qtm_command(CLI::App& serve, ServeQtmArgs& args);

// Subscribes to one stream of markerfilld and serves it over the Qualisys Track Manager
// real-time protocol (TCP) to any number of QTM clients. Exit codes as main().
int run_serve_qtm_command(const ServeQtmArgs& args);

}  // namespace markerfill::clients
