#pragma once

#include <CLI/CLI.hpp>
#include <string>

namespace markerfill::clients {

struct KeygenArgs {
  std::string name;    // writes NAME.key (secret, 0600) and NAME.pub
  bool force = false;  // overwrite existing files
};

CLI::App* add_keygen_command(CLI::App& app, KeygenArgs& args);

// Exit codes as main(): 0, 1 (cannot write, no CURVE in libzmq).
int run_keygen_command(const KeygenArgs& args);

}  // namespace markerfill::clients
