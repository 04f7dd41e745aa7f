#include "progress.hpp"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <utility>

namespace markerfill::clients {

namespace {
constexpr std::chrono::milliseconds redraw_period{200};
}  // namespace

Progress::Progress(std::string label, std::int64_t total, std::string unit)
    : label_(std::move(label)),
      unit_(std::move(unit)),
      enabled_(isatty(STDERR_FILENO) != 0),
      start_(std::chrono::steady_clock::now()),
      total_(total) {}

Progress::~Progress() {
  finish();
}

void Progress::start_locked() {
  // The thread starts with the first report, so a Progress that is never used costs nothing.
  if (enabled_ && !finished_ && !ticker_.joinable()) ticker_ = std::thread([this] { tick(); });
}

void Progress::update(std::int64_t done) {
  if (!enabled_) return;
  const std::lock_guard<std::mutex> lock(mutex_);
  done_ = done;
  stage_.clear();
  start_locked();
}

void Progress::update(std::int64_t done, std::int64_t total) {
  if (!enabled_) return;
  const std::lock_guard<std::mutex> lock(mutex_);
  done_ = done;
  total_ = total;
  stage_.clear();
  start_locked();
}

void Progress::stage(std::string text) {
  if (!enabled_) return;
  const std::lock_guard<std::mutex> lock(mutex_);
  stage_ = std::move(text);
  start_locked();
}

void Progress::print_line(const std::string& line) {
  const std::lock_guard<std::mutex> lock(mutex_);
  erase_locked();
  std::fprintf(stderr, "%s\n", line.c_str());
  std::fflush(stderr);
}

void Progress::finish() {
  std::thread ticker;
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
    finished_ = true;
    ticker = std::move(ticker_);
  }
  wake_.notify_all();
  if (ticker.joinable()) ticker.join();
  const std::lock_guard<std::mutex> lock(mutex_);
  erase_locked();
}

void Progress::tick() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (!stopping_) {
    wake_.wait_for(lock, redraw_period, [this] { return stopping_; });
    if (stopping_) break;
    if (std::chrono::steady_clock::now() - start_ >= show_after) draw_locked();
  }
}

void Progress::erase_locked() {
  if (!drawn_) return;
  std::fputs("\r\033[K", stderr);
  std::fflush(stderr);
  drawn_ = false;
}

void Progress::draw_locked() {
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  if (!stage_.empty()) {
    std::fprintf(stderr, "\r\033[K%s: %s, %.1f s", label_.c_str(), stage_.c_str(), seconds);
  } else if (total_ > 0) {
    const std::int64_t done = std::min(done_, total_);
    const double fraction = static_cast<double>(done) / static_cast<double>(total_);
    const int width = 30;
    const int filled = static_cast<int>(fraction * width);
    std::fprintf(stderr, "\r\033[K%s [%.*s%*s] %3d%% (%lld/%lld%s%s), %.1f s", label_.c_str(),
                 filled, "##############################", width - filled, "",
                 static_cast<int>(fraction * 100.0), static_cast<long long>(done),
                 static_cast<long long>(total_), unit_.empty() ? "" : " ", unit_.c_str(), seconds);
  } else {
    std::fprintf(stderr, "\r\033[K%s: %lld%s%s, %.1f s", label_.c_str(),
                 static_cast<long long>(done_), unit_.empty() ? "" : " ", unit_.c_str(), seconds);
  }
  std::fflush(stderr);
  drawn_ = true;
}

}  // namespace markerfill::clients
