#pragma once

// Programs under test as child processes (markerfilld, markerfill, peers' clients): spawn with
// their output to a pipe, a file or /dev/null, wait with a timeout, read what they printed;
// and free loopback ports for them. Shared by the tests and benchmarks that run real binaries.
#include <sys/types.h>

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace markerfill::test {

enum class ChildOutput {
  inherit,  // the test's own stream
  null,     // /dev/null
  pipe,     // a pipe the test reads (ChildProcess::out_fd / err_fd)
  file,     // SpawnOptions::file (stdout and stderr both, when both are `file`)
};

struct SpawnOptions {
  ChildOutput out = ChildOutput::inherit;
  ChildOutput err = ChildOutput::inherit;
  std::string file;     // for ChildOutput::file
  bool append = false;  // ChildOutput::file: append instead of truncating
  std::vector<std::pair<std::string, std::string>> environment;  // set in the child
  std::uint64_t address_space_bytes = 0;  // > 0: RLIMIT_AS in the child (as `prlimit --as`)

  // stdout and stderr on pipes.
  static SpawnOptions pipes();
  // stdout and stderr both to `path`.
  static SpawnOptions to_file(std::string path, bool append = false);
};

// argv[0] is found on PATH unless it has a '/'. A child still running when its ChildProcess is
// destroyed is killed (SIGKILL) and reaped; its pipes are closed.
class ChildProcess {
 public:
  ChildProcess() = default;
  explicit ChildProcess(const std::vector<std::string>& argv, const SpawnOptions& options = {});
  ChildProcess(ChildProcess&& other) noexcept;
  ChildProcess& operator=(ChildProcess&& other) noexcept;
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;
  ~ChildProcess();

  [[nodiscard]] bool started() const { return pid_ > 0 || exit_code_.has_value(); }
  [[nodiscard]] bool running() const { return pid_ > 0; }
  [[nodiscard]] pid_t pid() const { return pid_; }
  [[nodiscard]] int out_fd() const { return out_fd_; }
  [[nodiscard]] int err_fd() const { return err_fd_; }
  void signal(int number) const;

  // Exit code (128 + n for signal n) once the child exited within the timeout, else nullopt
  // (still running). After an exit, every call returns the same code.
  std::optional<int> wait(std::chrono::milliseconds timeout);
  // As wait(), but a child still running at the timeout is killed and -1 returned.
  int wait_or_kill(std::chrono::milliseconds timeout);

 private:
  void reset();
  pid_t pid_ = -1;
  int out_fd_ = -1;
  int err_fd_ = -1;
  std::optional<int> exit_code_;
};

// Reading a child's pipe (or any file descriptor), each bounded by its timeout.
std::string read_line(int fd, std::chrono::milliseconds timeout);  // without the '\n'
std::string read_all(int fd, std::chrono::milliseconds timeout);   // until end of file
std::string read_until(int fd, std::string_view needle, std::chrono::milliseconds timeout);
// What can be read now without blocking, appended to `text`.
void read_available(int fd, std::string& text);

std::string read_file(const std::string& path);
// True once `word` occurs `times` times in the file (re-read every 20 ms).
bool wait_for_text(const std::string& path, std::string_view word, std::size_t times,
                   std::chrono::milliseconds timeout);

// A loopback port free at the time of the call.
int free_tcp_port();
int free_udp_port();

}  // namespace markerfill::test
