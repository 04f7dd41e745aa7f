#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <string>
#include <thread>

namespace markerfill::clients {

// A progress line on stderr, only when stderr is a terminal (never when it is a pipe or a
// file, so logs stay clean). Drawn once the work has run for `show_after` (quick runs print
// nothing) and redrawn every 200 ms by a thread of its own, so a step that reports nothing for
// a while (the offline fill) still shows it is alive and how long it has taken.
class Progress {
 public:
  static constexpr std::chrono::milliseconds show_after{500};

  // total > 0: a bar of done / total; total <= 0: a count ("label: 1234 frames, 5.1 s").
  // `unit` names what is counted (may be empty).
  Progress(std::string label, std::int64_t total, std::string unit = "");
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void update(std::int64_t done);
  // The same when the total is known only once the work has started.
  void update(std::int64_t done, std::int64_t total);
  // What is being done when nothing is counted ("reading", "filling"): shown with the time
  // taken; a later update() shows the bar or count again.
  void stage(std::string text);
  // Prints one line of its own (a notice, a warning) without leaving the progress line
  // half-overwritten; the progress comes back on the next redraw.
  void print_line(const std::string& line);
  // Erases the line and stops redrawing (also done on destruction).
  void finish();

  [[nodiscard]] bool enabled() const { return enabled_; }

 private:
  void start_locked();
  void draw_locked();
  void erase_locked();
  void tick();

  const std::string label_;
  const std::string unit_;
  const bool enabled_;
  const std::chrono::steady_clock::time_point start_;
  std::mutex mutex_;  // guards the members below
  std::condition_variable wake_;
  std::thread ticker_;
  std::int64_t total_;
  std::int64_t done_ = 0;
  std::string stage_;
  bool drawn_ = false;
  bool stopping_ = false;
  bool finished_ = false;
};

}  // namespace markerfill::clients
