// markerfilld's per-stream memory estimate (AdmissionControl::estimate_stream_bytes, what the
// memory budget admits by) against the resident memory a stream really costs: for each size a
// fresh markerfilld (default settings) gets K streams of synthetic 100 Hz frames (smooth motion,
// rolling gaps) through the first model and, where the schedule reaches one within the run, a
// refit, then past the age where the nearest-pose predictor serves gaps, ending with a burst of
// as many gaps at once as it gives libraries (the estimate's worst case); the daemon's resident set
// (VmRSS) and peak (VmHWM, /proc/PID/status) growth over its idle baseline, divided by K, printed
// beside the estimate with their ratio (estimate / peak). The input is paced (at the stream's rate,
// small high-water marks) so that queued messages do not count.
//
// Usage: markerfill_bench_daemon_memory [--sizes 50,100,200,350,512] [--streams K]
//   default sizes 50,100,200,350,512 with K = 2 (about 90 s on two cores).
//   MARKERFILL_BENCH_LOG=1 prints each daemon's log.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>
#include <zmq.hpp>

#include "child_process.hpp"
#include "markerfill/engine/streaming_filler.hpp"
#include "markerfill/protocol/codec.hpp"
#include "markerfill/protocol/topic.hpp"
#include "markerfill/server/admission_control.hpp"
#include "markerfill/server/config.hpp"

namespace {

using namespace std::chrono_literals;
using SteadyClock = std::chrono::steady_clock;
namespace protocol = markerfill::protocol;

constexpr double rate_hz = 100.0;

std::vector<long> parse_sizes(const std::string& text) {
  std::vector<long> sizes;
  std::size_t at = 0;
  while (at < text.size()) {
    const std::size_t comma = std::min(text.find(',', at), text.size());
    sizes.push_back(std::atol(text.substr(at, comma - at).c_str()));
    if (sizes.back() <= 0) return {};
    at = comma + 1;
  }
  return sizes;
}

// kB field of /proc/PID/status ("VmRSS", "VmHWM") in bytes; 0 when absent.
double proc_status_bytes(pid_t pid, const std::string& field) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(field + ":", 0) == 0) return 1024.0 * std::atof(line.c_str() + field.size() + 1);
  }
  return 0.0;
}

// markerfilld as a child; its stderr is read on a thread (the endpoints, then kept).
class DaemonProcess {
 public:
  explicit DaemonProcess(const std::vector<std::string>& extra) {
    std::vector<std::string> argv = {MARKERFILLD_PATH, "--input", "tcp://127.0.0.1:*", "--output",
                                     "tcp://127.0.0.1:*"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    markerfill::test::SpawnOptions options;
    options.err = markerfill::test::ChildOutput::pipe;
    child_ = markerfill::test::ChildProcess(argv, options);
    if (!child_.running()) return;
    reader_ = std::thread([this, fd = child_.err_fd()] {
      char buffer[4096];
      while (true) {
        const ssize_t n = read(fd, buffer, sizeof buffer);
        if (n <= 0) break;
        const std::lock_guard lock(mutex_);
        log_.append(buffer, static_cast<std::size_t>(n));
      }
    });
    const auto deadline = SteadyClock::now() + 10s;
    while (SteadyClock::now() < deadline) {
      {
        const std::lock_guard lock(mutex_);
        const std::size_t in = log_.find("input=");
        const std::size_t out = log_.find(" output=");
        const std::size_t end = log_.find(" session=");
        if (in != std::string::npos && out != std::string::npos && end != std::string::npos) {
          input_ = log_.substr(in + 6, out - in - 6);
          output_ = log_.substr(out + 8, end - out - 8);
          return;
        }
      }
      std::this_thread::sleep_for(10ms);
    }
  }
  ~DaemonProcess() {
    child_.signal(SIGTERM);
    child_.wait_or_kill(30s);
    if (reader_.joinable()) reader_.join();  // the pipe ends with the child
  }
  DaemonProcess(const DaemonProcess&) = delete;
  DaemonProcess& operator=(const DaemonProcess&) = delete;

  [[nodiscard]] pid_t pid() const { return child_.pid(); }
  [[nodiscard]] const std::string& input() const { return input_; }
  [[nodiscard]] const std::string& output() const { return output_; }
  std::string log() {
    const std::lock_guard lock(mutex_);
    return log_;
  }

 private:
  markerfill::test::ChildProcess child_;
  std::thread reader_;
  std::mutex mutex_;
  std::string log_;
  std::string input_;
  std::string output_;
};

bool send(zmq::socket_t& push, const protocol::Message& message, std::vector<std::byte>& buffer) {
  if (!protocol::encode(message, buffer).ok()) return false;
  return push.send(zmq::const_buffer(buffer.data(), buffer.size()), zmq::send_flags::none)
      .has_value();
}

// Marker k at a smooth path of its own; every 7th marker in turn missing for 20 of 40 frames, and
// the first `burst` markers missing at once.
protocol::FrameMessage frame(const std::string& stream, long markers, std::uint64_t t, long burst) {
  protocol::FrameMessage f;
  f.stream = stream;
  f.sequence = t;
  f.source_frame = static_cast<std::int64_t>(t);
  f.metadata_version = 1;
  const double time = static_cast<double>(t) / rate_hz;
  for (long k = 0; k < markers; ++k) {
    const double kk = static_cast<double>(k);
    const bool gap = k < burst || ((k % 7) == static_cast<long>((t / 40) % 7) && (t % 40) < 20);
    const double nan = std::nan("");
    f.positions_mm.push_back(gap ? nan : 100.0 * std::sin(kk) + 300.0 * std::sin(time + kk / 9.0));
    f.positions_mm.push_back(gap ? nan : 100.0 * std::cos(kk) + 200.0 * std::cos(1.3 * time));
    f.positions_mm.push_back(gap ? nan : 1000.0 + 5.0 * kk + 150.0 * std::sin(2.1 * time + kk));
    f.states.push_back(gap ? protocol::MarkerState::missing : protocol::MarkerState::observed);
  }
  return f;
}

struct StreamState {
  std::uint64_t frames_in = 0;
  std::uint32_t model_version = 0;
  std::uint32_t refits = 0;
};

}  // namespace

int main(int argc, char** argv) {
  std::vector<long> sizes = parse_sizes("50,100,200,350,512");
  int streams = 2;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--sizes") == 0 && i + 1 < argc) {
      sizes = parse_sizes(argv[++i]);
    } else if (std::strcmp(argv[i], "--streams") == 0 && i + 1 < argc) {
      streams = std::atoi(argv[++i]);
    } else {
      std::fprintf(stderr, "usage: %s [--sizes M,M,...] [--streams K]\n", argv[0]);
      return 2;
    }
  }
  if (sizes.empty() || streams < 1) {
    std::fprintf(stderr, "--sizes: markers[,markers...]; --streams >= 1\n");
    return 2;
  }
  const double mib = 1024.0 * 1024.0;
  std::printf("# markerfilld (default settings), %d streams per size at %.0f Hz, paced input\n",
              streams, rate_hz);
  std::printf("# growth = /proc/PID/status over the idle daemon, per stream\n");
  std::printf("%8s %7s %7s %6s %13s %14s %14s %7s\n", "markers", "frames", "refits", "burst",
              "estimate_MiB", "rss_growth_MiB", "peak_growth_MiB", "ratio");
  const markerfill::server::Config defaults;
  for (const long markers : sizes) {
    // The schedule as the daemon's filler has it (the refit interval grows with the size).
    const markerfill::engine::StreamingOptions options =
        markerfill::engine::StreamingFiller(3 * markers,
                                            markerfill::server::stream_options(defaults, rate_hz))
            .options();
    const std::int64_t first_model =
        options.warmup_frames + options.first_fit_delay_frames + options.lag_frames;
    const bool refit_in_run =
        options.refit_interval_frames > 0 && options.refit_interval_frames <= 1500;
    const std::int64_t model_frames =
        first_model + 50 +
        (refit_in_run ? options.refit_interval_frames + options.refit_delay_frames + 8 : 0);
    // The burst: once gaps get nearest-pose libraries, as many gaps at once as the estimate
    // counts, leaving markers to describe them, and long enough for every library to be filled
    // (rows_per_push rows per frame over all gaps).
    const std::int64_t burst_start =
        std::max(model_frames, options.exemplar.min_stream_frames + 20);
    const long burst_markers =
        std::min<long>(options.exemplar.max_gaps,
                       std::max<long>(0, markers - 2 * options.exemplar.describing_markers));
    const std::int64_t burst_frames =
        20 + burst_markers * options.exemplar.library_frames / options.exemplar.rows_per_push;
    const std::int64_t frames = burst_start + burst_frames;

    DaemonProcess daemon({"--input-hwm", "64", "--status-interval-ms", "200", "--log-level", "info",
                          "--max-stream-opens-per-s", "0"});
    if (daemon.input().empty()) {
      std::fprintf(stderr, "markerfilld did not start: %s\n", daemon.log().c_str());
      return 1;
    }
    zmq::context_t context(1);
    zmq::socket_t push(context, zmq::socket_type::push);
    push.set(zmq::sockopt::sndhwm, 16);
    push.set(zmq::sockopt::sndtimeo, 30000);
    push.set(zmq::sockopt::linger, 0);
    push.connect(daemon.input());
    zmq::socket_t sub(context, zmq::socket_type::sub);
    sub.set(zmq::sockopt::linger, 0);
    std::vector<std::string> names;
    for (int s = 0; s < streams; ++s) {
      names.push_back("mem" + std::to_string(s));
      sub.set(zmq::sockopt::subscribe, protocol::topic(names.back(), protocol::TopicKind::status));
    }
    sub.connect(daemon.output());
    std::this_thread::sleep_for(700ms);  // started, connected, idle
    const double baseline_rss = proc_status_bytes(daemon.pid(), "VmRSS");

    std::vector<std::byte> buffer;
    for (const std::string& name : names) {
      protocol::MetadataMessage m;
      m.stream = name;
      m.metadata_version = 1;
      m.rate_hz = rate_hz;
      for (long k = 0; k < markers; ++k) {
        std::string marker = std::to_string(k);
        marker.insert(marker.begin(), 'M');  // (not "M" + …: a GCC 12 -Wrestrict false positive)
        m.marker_names.push_back(std::move(marker));
      }
      (void)send(push, m, buffer);
    }
    // At the stream's rate: refits land on the frame-count schedule (at full speed they are
    // late and the stream ends first).
    const SteadyClock::time_point start = SteadyClock::now();
    for (std::int64_t t = 0; t < frames; ++t) {
      std::this_thread::sleep_until(
          start + std::chrono::microseconds(static_cast<std::int64_t>(1e6 * t / rate_hz)));
      for (const std::string& name : names) {
        const long burst = t >= burst_start ? burst_markers : 0;
        if (!send(push, frame(name, markers, static_cast<std::uint64_t>(t), burst), buffer)) {
          const std::string log = daemon.log();
          std::fprintf(stderr, "%ld markers: the daemon stopped reading: %s\n", markers,
                       log.substr(log.size() > 2000 ? log.size() - 2000 : 0).c_str());
          return 1;
        }
      }
    }
    // Until every stream has all its frames and its models (first, and the refit in the run).
    std::vector<StreamState> state(names.size());
    const std::uint32_t want_version = 1;  // a refit launched in the run is counted in the peak
    const auto deadline = SteadyClock::now() + 120s;
    auto done = [&] {
      for (const StreamState& s : state) {
        if (s.frames_in < static_cast<std::uint64_t>(frames) || s.model_version < want_version)
          return false;
      }
      return true;
    };
    while (!done() && SteadyClock::now() < deadline) {
      zmq_pollitem_t item{sub.handle(), 0, ZMQ_POLLIN, 0};
      zmq::poll(&item, 1, 100ms);
      if ((item.revents & ZMQ_POLLIN) == 0) continue;
      zmq::message_t topic;
      zmq::message_t payload;
      (void)sub.recv(topic);
      if (!topic.more()) continue;
      (void)sub.recv(payload);
      const auto decoded = protocol::decode(std::span<const std::byte>(
          static_cast<const std::byte*>(payload.data()), payload.size()));
      if (!decoded) continue;
      const auto* status = std::get_if<protocol::StatusMessage>(&*decoded);
      if (status == nullptr) continue;
      for (std::size_t s = 0; s < names.size(); ++s) {
        if (status->stream != names[s]) continue;
        const auto& d = status->details;
        state[s].frames_in = d.value("frames_in", std::uint64_t{0});
        if (d.contains("model")) {
          state[s].model_version = d["model"].value("version", 0U);
          state[s].refits = d["model"].value("refits", 0U);
        }
      }
    }
    if (!done()) {
      std::fprintf(stderr,
                   "%ld markers: the streams did not finish in time (frames_in %llu, model v%u of "
                   "%lld frames, v%u)\n",
                   markers, static_cast<unsigned long long>(state[0].frames_in),
                   state[0].model_version, static_cast<long long>(frames), want_version);
      return 1;
    }
    std::this_thread::sleep_for(1500ms);  // the last fits end
    const double rss = proc_status_bytes(daemon.pid(), "VmRSS");
    const double peak = proc_status_bytes(daemon.pid(), "VmHWM");
    const double estimate =
        static_cast<double>(markerfill::server::AdmissionControl::estimate_stream_bytes(
            defaults, static_cast<std::size_t>(markers), rate_hz));
    const double rss_growth = (rss - baseline_rss) / streams;
    const double peak_growth = (peak - baseline_rss) / streams;
    std::uint32_t refits = 0;
    for (const StreamState& s : state) refits += s.refits;
    std::printf("%8ld %7lld %7u %6ld %13.1f %14.1f %14.1f %7.2f\n", markers,
                static_cast<long long>(frames), refits, burst_markers, estimate / mib,
                rss_growth / mib, peak_growth / mib, estimate / peak_growth);
    std::fflush(stdout);
    if (std::getenv("MARKERFILL_BENCH_LOG") != nullptr)
      std::fprintf(stderr, "%s\n", daemon.log().c_str());
  }
  return 0;
}
