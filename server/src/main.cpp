#include <cstdio>
#include <exception>
#include <new>
#include <optional>
#include <string>

#include "markerfill/server/daemon.hpp"

namespace {

// --check-config also binds both endpoints (and releases them at once), so an endpoint that
// is in use or cannot be bound fails the check, not the real start.
int check_config(int argc, char** argv) {
  const markerfill::server::CommandLine line = markerfill::server::parse_command_line(argc, argv);
  if (!line.check_config || line.exit_code != 0) return -1;
  markerfill::server::Config config = line.config;
  config.handle_signals = false;
  config.log_level = "off";
  markerfill::server::Daemon daemon(config);
  if (const auto error = daemon.bind(); !error) {
    std::fprintf(stderr, "markerfilld: invalid configuration: %s\n", error.error().message.c_str());
    return 2;
  }
  std::printf("%s\n", line.message.c_str());
  return 0;
}

}  // namespace

// No exception leaves main: out of memory or anything unexpected is one line and exit 1.
int main(int argc, char** argv) {
  try {
    if (const int code = check_config(argc, argv); code >= 0) return code;
    return markerfill::server::daemon_main(argc, argv);
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "markerfilld: out of memory\n");
  } catch (const std::exception& error) {
    std::fprintf(stderr, "markerfilld: fatal error: %s\n", error.what());
  } catch (...) {
    std::fprintf(stderr, "markerfilld: fatal error\n");
  }
  return 1;
}
