#pragma once

#include <CLI/CLI.hpp>
#include <optional>
#include <string>

#include "stream_support.hpp"

namespace markerfill::clients {

struct ReplayArgs {
  std::string input;
  std::string endpoint;            // the daemon's PULL input, e.g. tcp://127.0.0.1:5555
  std::string stream;              // default: the file name stem as a stream name
  std::string rate = "realtime";   // realtime (the file's rate) | max | a rate in Hz
  bool loop = false;               // repeat the recording until interrupted (or `passes`)
  std::optional<long> passes;      // passes over the file; default 1, or unbounded with --loop
  std::string occlude;             // see parse_occlusion_spec
  std::string units;               // length unit of files that state none (CSV); default mm
  double metadata_period_s = 1.0;  // Metadata is re-sent this often (steady clock)
  long timeout_ms = 5000;          // connecting, or a send blocked this long, is an error
  bool quiet = false;
  // The daemon's output endpoint, watched for a rejection of our stream and for its
  // end-of-stream; "" = next to --to (tcp port + 1, the daemon's default layout), "none" = off.
  std::string status_from;
  CurveClientArgs curve;
};

CLI::App* add_replay_command(CLI::App& app, ReplayArgs& args);

// Sends Metadata, every frame (positions converted to mm, as protocol v1 requires) and
// EndOfStream to a PUSH-connected endpoint. Exit codes as main(): 0, 1 (file or daemon), 2
// (usage, including a bad --occlude spec).
int run_replay_command(const ReplayArgs& args);

}  // namespace markerfill::clients
