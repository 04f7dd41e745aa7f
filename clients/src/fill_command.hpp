#pragma once

#include <CLI/CLI.hpp>
#include <optional>
#include <string>

#include "markerfill/app/fill_request.hpp"

namespace markerfill::clients {

// `markerfill fill INPUT OUTPUT`: the flags of app::FillFileRequest.
struct FillArgs {
  std::string input;
  std::string output;
  std::string units;              // for files without units (CSV)
  std::optional<double> rate_hz;  // for files without a frame rate (CSV)
  bool quiet = false;
  bool in_place = false;  // allow OUTPUT to be INPUT (replaced atomically)
  app::FillRequest request;
};

CLI::App* add_fill_command(CLI::App& app, FillArgs& args);

// Parses nothing: runs the fill of args (app::fill_file) and prints its lines. Exit 0 ok, 1 I/O
// error, 2 usage.
int run_fill_command(const FillArgs& args);

}  // namespace markerfill::clients
