#pragma once

#include <CLI/CLI.hpp>
#include <cstdint>
#include <string>
#include <vector>

namespace markerfill::clients {

struct EvaluateArgs {
  std::vector<std::string> inputs;
  std::string gaps = "12,60,120,240";  // frames, or seconds with an "s" suffix ("0.5s")
  std::string markers = "1,3,6,all";   // hidden marker counts; all / blackout = every marker
  long repeats = 50;
  std::uint64_t seed = 1;
  std::string methods = "all";
  long gaps_per_trial = 0;  // 0 = pack as many non-overlapping gaps as fit
  std::string out;
  std::string plot;
  std::string json;
  std::string gaps_csv;  // one row per simulated gap
  std::string units;     // for files without units (CSV)
  double rate_hz = 0.0;  // for files without a frame rate (CSV); 0 = none
  bool no_timing = false;
  bool quiet = false;
};

CLI::App* add_evaluate_command(CLI::App& app, EvaluateArgs& args);
int run_evaluate_command(const EvaluateArgs& args);

}  // namespace markerfill::clients
