#include "markerfill/keys/curve_keys.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zmq.h>

#include <cerrno>
#include <cstring>
#include <fstream>

namespace markerfill::keys {
namespace {

constexpr std::size_t z85_key_chars = 40;
constexpr const char* public_key_header = "# markerfill CURVE public key";

std::string trim(const std::string& line) {
  const std::size_t begin = line.find_first_not_of(" \t\r\n");
  if (begin == std::string::npos) return "";
  const std::size_t end = line.find_last_not_of(" \t\r\n");
  return line.substr(begin, end - begin + 1);
}

Expected<void, Error> write_file(const std::string& path, const std::string& text, mode_t mode,
                                 bool overwrite) {
  const int flags = O_WRONLY | O_CREAT | (overwrite ? O_TRUNC : O_EXCL);
  const int fd = ::open(path.c_str(), flags, mode);
  if (fd < 0) return Error{"cannot create " + path + ": " + std::strerror(errno)};
  // An existing file keeps its mode under O_TRUNC; a secret must not stay world-readable.
  if (::fchmod(fd, mode) != 0 ||
      ::write(fd, text.data(), text.size()) != static_cast<ssize_t>(text.size())) {
    const std::string error = std::strerror(errno);
    ::close(fd);
    return Error{"cannot write " + path + ": " + error};
  }
  if (::close(fd) != 0) return Error{"cannot write " + path + ": " + std::strerror(errno)};
  return {};
}

}  // namespace

bool curve_available() {
  return zmq_has("curve") != 0;
}

bool is_z85_key(const std::string& text) {
  if (text.size() != z85_key_chars) return false;
  std::uint8_t bytes[32];
  return zmq_z85_decode(bytes, text.c_str()) != nullptr;
}

Expected<CurveKeyPair, Error> generate_key_pair() {
  if (!curve_available()) return Error{"this libzmq was built without CURVE"};
  char public_z85[z85_key_chars + 1] = {};
  char secret_z85[z85_key_chars + 1] = {};
  if (zmq_curve_keypair(public_z85, secret_z85) != 0) {
    return Error{std::string("zmq_curve_keypair failed: ") + zmq_strerror(zmq_errno())};
  }
  return CurveKeyPair{public_z85, secret_z85};
}

Expected<std::string, Error> public_key_of(const std::string& secret_z85) {
  if (!is_z85_key(secret_z85)) return Error{"not a Z85 CURVE key"};
  char public_z85[z85_key_chars + 1] = {};
  if (zmq_curve_public(public_z85, secret_z85.c_str()) != 0) {
    return Error{std::string("zmq_curve_public failed: ") + zmq_strerror(zmq_errno())};
  }
  return std::string(public_z85);
}

Expected<std::vector<std::string>, Error> read_key_list(const std::string& path) {
  std::ifstream in(path);
  if (!in) return Error{"cannot read key file " + path};
  std::vector<std::string> keys;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    const std::string text = trim(line);
    if (text.empty() || text.front() == '#') continue;
    if (!is_z85_key(text)) {
      return Error{path + ":" + std::to_string(number) + ": not a 40-character Z85 CURVE key"};
    }
    keys.push_back(text);
  }
  if (keys.empty()) return Error{path + ": no key"};
  return keys;
}

Expected<std::string, Error> read_key_file(const std::string& path) {
  Expected<std::vector<std::string>, Error> keys = read_key_list(path);
  if (!keys) return keys.error();
  const std::vector<std::string>& list = *keys;
  if (list.size() != 1) return Error{path + ": expected exactly one key"};
  return list.front();
}

Expected<std::string, Error> read_secret_key_file(const std::string& path) {
  Expected<std::string, Error> key = read_key_file(path);
  if (!key) return key;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    if (trim(line).rfind(public_key_header, 0) == 0) {
      return Error{path + " holds a public key (keygen's NAME.pub); pass the secret NAME.key"};
    }
  }
  return key;
}

Expected<void, Error> write_key_pair(const std::string& name, const CurveKeyPair& keys,
                                     bool overwrite) {
  const std::string secret_path = name + ".key";
  const std::string public_path = name + ".pub";
  if (!overwrite) {
    for (const std::string& path : {secret_path, public_path}) {
      struct stat info = {};
      if (::lstat(path.c_str(), &info) == 0) {
        return Error{"cannot write " + path + ": it exists (--force overwrites both files)"};
      }
    }
  }
  Expected<void, Error> written =
      write_file(secret_path,
                 "# markerfill CURVE secret key (Z85); keep it private\n" + keys.secret_z85 + "\n",
                 0600, overwrite);
  if (!written) return written;
  written =
      write_file(public_path, std::string(public_key_header) + " (Z85)\n" + keys.public_z85 + "\n",
                 0644, overwrite);
  if (!written) ::unlink(secret_path.c_str());
  return written;
}

}  // namespace markerfill::keys
