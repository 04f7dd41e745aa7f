#include "keygen_command.hpp"

#include <cstdio>

#include "markerfill/keys/curve_keys.hpp"

namespace markerfill::clients {

CLI::App* add_keygen_command(CLI::App& app, KeygenArgs& args) {
  CLI::App* keygen = app.add_subcommand(
      "keygen",
      "Write a CURVE key pair: NAME.key (secret, mode 0600) and NAME.pub (public), Z85. "
      "markerfilld --curve-key takes a .key, --curve-allow a file of client .pub keys; clients "
      "take --curve-server DAEMON.pub --curve-key CLIENT.key.");
  keygen->add_option("name", args.name, "Path prefix of the two files")->required();
  keygen->add_flag("--force", args.force, "Overwrite existing key files");
  return keygen;
}

int run_keygen_command(const KeygenArgs& args) {
  const Expected<keys::CurveKeyPair, Error> pair = keys::generate_key_pair();
  if (!pair) {
    std::fprintf(stderr, "markerfill keygen: %s\n", pair.error().message.c_str());
    return 1;
  }
  if (const Expected<void, Error> written = keys::write_key_pair(args.name, *pair, args.force);
      !written) {
    std::fprintf(stderr, "markerfill keygen: %s\n", written.error().message.c_str());
    return 1;
  }
  std::printf("%s\n", pair->public_z85.c_str());
  return 0;
}

}  // namespace markerfill::clients
