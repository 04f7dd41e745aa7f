#pragma once

#include <CLI/CLI.hpp>
#include <string>

namespace markerfill::clients {

struct FleetStatusArgs {
  std::string redis;  // redis://HOST:PORT of the fleet
  bool json = false;  // the workers' status objects as one JSON array
};

CLI::App* add_fleet_status_command(CLI::App& app, FleetStatusArgs& args);

// Prints the fleet: one line per worker (Redis state, streams owned, takeovers, duplicates
// refused) and one per stream it owns (last input ID, lag behind the input). Exit 0, 1 when
// Redis is unreachable, 2 for a bad URL.
int run_fleet_status_command(const FleetStatusArgs& args);

}  // namespace markerfill::clients
