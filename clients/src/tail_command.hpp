#pragma once

#include <CLI/CLI.hpp>
#include <cstdio>
#include <optional>
#include <string>

#include "stream_support.hpp"

namespace markerfill::clients {

struct TailArgs {
  std::string endpoint;            // the daemon's PUB output
  std::string stream;              // "" = every stream and $daemon/status
  std::optional<long> frames;      // stop after this many frames (default: until interrupted)
  std::optional<long> timeout_ms;  // stop with exit 1 after this long without a message
  CurveClientArgs curve;
};

CLI::App* add_tail_command(CLI::App& app, TailArgs& args);

// Prints one line per received message to `out`: frames (stream, seq, source frame, marker
// state counts, latency), metadata, status and end-of-stream; undecodable messages as a
// "! ..." line, counted and summarised on stderr at the end.
int run_tail_command(const TailArgs& args, std::FILE* out = stdout);

}  // namespace markerfill::clients
