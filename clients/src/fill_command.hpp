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
  // --batch MANIFEST --out-dir DIR: many trials (app::fill_batch) instead of INPUT OUTPUT.
  std::string batch;
  std::string out_dir;
  std::string out_ext;
  long jobs = 0;      // 0: the core count
  std::string shard;  // "I/N", 0-based; empty: from the Slurm / Kubernetes environment
};

CLI::App* add_fill_command(CLI::App& app, FillArgs& args);

// Parses nothing: runs the fill of args (app::fill_file, or app::fill_batch with --batch) and
// prints its lines. Exit 0 ok (batch: every trial ok or skipped), 1 I/O error (batch: a trial
// failed), 2 usage.
int run_fill_command(const FillArgs& args);

}  // namespace markerfill::clients
