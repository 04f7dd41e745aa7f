// Memory estimate of `markerfill fill` against its measured peak: for each size, a trial from
// scripts/gen-wide-csv (segments on random walks, a few interior gaps), the real markerfill
// binary filling it offline (default flags, --max-memory-gib 0), its peak resident set size
// (wait4 ru_maxrss, the figure /usr/bin/time -v reports as "Maximum resident set size") and
// app::estimate_fill_bytes side by side, with their ratio (estimate / peak) and the model
// fit's path (pairwise moments or complete frames, app::fit_uses_pairwise_moments).
//
// Usage: markerfill_bench_fill_memory [--sizes MARKERSxFRAMES,...] [--dir DIR] [--keep]
//   default sizes 50x4000,50x20000,200x2000,500x1000,500x40,1000x200,1000x40,2000x80,3000x40
//   (with 40 frames the fit is pairwise, with more from complete frames; the last two take
//   minutes and 4-10 GB: the fit is O(markers^3)).
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "markerfill/app/fill_limits.hpp"
#include "markerfill/formats/trial_io.hpp"

namespace {

struct Size {
  long markers = 0;
  long frames = 0;
};

struct Run {
  int exit_code = -1;
  double peak_bytes = 0.0;
  double seconds = 0.0;
};

std::vector<Size> parse_sizes(const std::string& text) {
  std::vector<Size> sizes;
  std::size_t at = 0;
  while (at < text.size()) {
    const std::size_t comma = std::min(text.find(',', at), text.size());
    const std::string item = text.substr(at, comma - at);
    const std::size_t x = item.find('x');
    if (x == std::string::npos) return {};
    sizes.push_back(Size{std::atol(item.substr(0, x).c_str()), std::atol(item.c_str() + x + 1)});
    if (sizes.back().markers <= 0 || sizes.back().frames <= 0) return {};
    at = comma + 1;
  }
  return sizes;
}

Run run(const std::vector<std::string>& args, bool quiet_stderr) {
  std::vector<std::string> storage = args;
  std::vector<char*> argv;
  for (std::string& a : storage) argv.push_back(a.data());
  argv.push_back(nullptr);
  const auto start = std::chrono::steady_clock::now();
  const pid_t pid = fork();
  if (pid == 0) {
    if (quiet_stderr) std::freopen("/dev/null", "w", stderr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  Run out;
  int status = 0;
  rusage usage{};
  if (pid < 0 || wait4(pid, &status, 0, &usage) != pid) return out;
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  out.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  out.peak_bytes = static_cast<double>(usage.ru_maxrss) * 1024.0;  // Linux: kilobytes
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<Size> sizes =
      parse_sizes("50x4000,50x20000,200x2000,500x1000,500x40,1000x200,1000x40,2000x80,3000x40");
  std::filesystem::path dir = std::filesystem::temp_directory_path() / "markerfill-fill-memory";
  bool keep = false;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--sizes") == 0 && i + 1 < argc) {
      sizes = parse_sizes(argv[++i]);
      if (sizes.empty()) {
        std::fprintf(stderr, "--sizes: MARKERSxFRAMES[,MARKERSxFRAMES...]\n");
        return 2;
      }
    } else if (std::strcmp(argv[i], "--dir") == 0 && i + 1 < argc) {
      dir = argv[++i];
    } else if (std::strcmp(argv[i], "--keep") == 0) {
      keep = true;
    } else {
      std::fprintf(stderr, "usage: %s [--sizes MARKERSxFRAMES,...] [--dir DIR] [--keep]\n",
                   argv[0]);
      return 2;
    }
  }
  std::filesystem::create_directories(dir);
  const double gib = 1024.0 * 1024.0 * 1024.0;
  std::printf("# markerfill fill (offline fused, default flags) on scripts/gen-wide-csv trials\n");
  std::printf("# peak = max resident set size of the process (wait4 ru_maxrss)\n");
  std::printf("%8s %7s %9s %12s %10s %7s %9s\n", "markers", "frames", "fit", "estimate_GiB",
              "peak_GiB", "ratio", "fill_s");
  for (const Size& size : sizes) {
    const std::string csv =
        (dir / ("m" + std::to_string(size.markers) + "x" + std::to_string(size.frames) + ".csv"))
            .string();
    const std::string out = (dir / "filled.csv").string();
    if (!std::filesystem::exists(csv)) {
      const Run made = run({"/usr/bin/env", "python3", MARKERFILL_GEN_WIDE_CSV,
                            std::to_string(size.markers), std::to_string(size.frames), csv},
                           false);
      if (made.exit_code != 0) {
        std::fprintf(stderr, "gen-wide-csv failed for %ldx%ld\n", size.markers, size.frames);
        return 1;
      }
    }
    const Run fill = run(
        {MARKERFILL_PATH, "fill", csv, out, "--units", "mm", "-q", "--max-memory-gib", "0"}, false);
    markerfill::formats::ReadOptions read_options;
    read_options.fallback_units = "mm";
    const auto trial = markerfill::formats::read_trial(csv, read_options);
    if (!trial) {
      std::fprintf(stderr, "%s: %s\n", csv.c_str(), trial.error().message.c_str());
      return 1;
    }
    const bool pairwise = markerfill::app::fit_uses_pairwise_moments(
        trial->positions, markerfill::engine::ModelOptions{});
    const double estimate =
        markerfill::app::estimate_fill_bytes(size.frames, size.markers, pairwise);
    const char* fit = pairwise ? "pairwise" : "complete";
    if (fill.exit_code != 0) {
      std::printf("%8ld %7ld %9s %12.3f %10s %7s %9.1f  (exit %d)\n", size.markers, size.frames,
                  fit, estimate / gib, "-", "-", fill.seconds, fill.exit_code);
    } else {
      std::printf("%8ld %7ld %9s %12.3f %10.3f %7.2f %9.1f\n", size.markers, size.frames, fit,
                  estimate / gib, fill.peak_bytes / gib, estimate / fill.peak_bytes, fill.seconds);
    }
    std::fflush(stdout);
    std::filesystem::remove(out);
    if (!keep) std::filesystem::remove(csv);
  }
  return 0;
}
