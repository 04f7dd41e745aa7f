#pragma once

#include <CLI/CLI.hpp>
#include <optional>
#include <string>

#include "stream_support.hpp"

namespace markerfill::clients {

struct BridgeNatNetArgs {
  std::string server;             // the NatNet server's IPv4 address (Motive's machine)
  std::string local = "0.0.0.0";  // our interface address (multicast join, command socket)
  std::string multicast;          // data group; "" = as the server announces it
  bool unicast = false;           // ask for unicast data even when the server multicasts
  int command_port = 1510;        // the server's command port
  std::optional<int> data_port;   // default: as the server announces (1511)
  std::string endpoint;           // the daemon's PULL input
  std::string stream;
  std::optional<double> rate_hz;         // default: the server's answer to FrameRate
  std::string source_filled = "source";  // source | missing | observed (ModelSolved markers)
  double metadata_period_s = 1.0;        // Metadata is re-sent this often
  double status_period_s = 10.0;         // status line on stderr this often (0 = only at exit)
  long timeout_ms = 5000;                // handshake answers and the first daemon send
  std::optional<long> max_frames;        // stop after this many frames (tests, benchmarks)
  bool quiet = false;
  CurveClientArgs curve;
};

CLI::App* add_bridge_natnet_command(CLI::App& bridge, BridgeNatNetArgs& args);

// Connects to a NatNet server (server info, frame rate, model definitions), receives its
// frames (multicast or unicast) and streams the labelled markers to markerfilld. Runs until
// interrupted; exit codes as main(): 0, 1 (server, daemon or socket), 2 (usage).
int run_bridge_natnet_command(const BridgeNatNetArgs& args);

}  // namespace markerfill::clients
