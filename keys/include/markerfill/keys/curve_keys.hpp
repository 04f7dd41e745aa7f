#pragma once

#include <string>
#include <vector>

#include "markerfill/common/expected.hpp"

namespace markerfill::keys {

// CURVE key files as `markerfill keygen NAME` writes them: `#` comment lines and one Z85 key
// (40 characters) — NAME.key holds the secret key (mode 0600), NAME.pub the public key. An
// allow list is any number of public keys, one per line (e.g. `cat a.pub b.pub`).

// True when libzmq was built with CURVE (libsodium), i.e. zmq_has("curve").
[[nodiscard]] bool curve_available();

struct CurveKeyPair {
  std::string public_z85;
  std::string secret_z85;
};

// A fresh key pair, or what is wrong.
[[nodiscard]] Expected<CurveKeyPair, Error> generate_key_pair();
// The public key of a secret key (both Z85), or what is wrong.
[[nodiscard]] Expected<std::string, Error> public_key_of(const std::string& secret_z85);

// The single Z85 key in a key file, or what is wrong naming the file.
[[nodiscard]] Expected<std::string, Error> read_key_file(const std::string& path);
// The secret key in a key file, or what is wrong naming the file: also refused when the file is
// marked as keygen's public key (its `# markerfill CURVE public key` line), so that passing
// NAME.pub where NAME.key belongs fails at start instead of at the handshake.
[[nodiscard]] Expected<std::string, Error> read_secret_key_file(const std::string& path);
// Every Z85 key in an allow-list file (at least one), or what is wrong naming the file.
[[nodiscard]] Expected<std::vector<std::string>, Error> read_key_list(const std::string& path);

// Writes NAME.key (0600, created exclusively unless `overwrite`) and NAME.pub (0644). Without
// `overwrite`, refused before anything is written when either file exists (a new NAME.key beside
// an old NAME.pub would be a mismatched pair); if NAME.pub cannot be written, NAME.key is removed.
[[nodiscard]] Expected<void, Error> write_key_pair(const std::string& name,
                                                   const CurveKeyPair& keys, bool overwrite);

[[nodiscard]] bool is_z85_key(const std::string& text);

}  // namespace markerfill::keys
