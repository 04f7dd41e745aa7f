#pragma once

#include <atomic>
#include <memory>
#include <mutex>
#include <vector>

#include "markerfill/engine/streaming_filler.hpp"

namespace markerfill::server {

// Where markerfilld's model fits run: each on a thread of its own, its result promised to the
// filler that launched it. cancel_all() (at shutdown) keeps every fit from holding up the exit:
// it fulfils each pending promise with "no model" at once, and the fits give up at their next
// check (ScopedRefitCancel) on threads that own everything they touch and are not waited for
// (an eigen-decomposition in progress is not interruptible).
class FitLauncher {
 public:
  FitLauncher();
  FitLauncher(const FitLauncher&) = delete;
  FitLauncher& operator=(const FitLauncher&) = delete;

  // A launcher for one filler. Its first fit keeps the daemon's priority, later ones (refits)
  // run at nice +10. Fits launched after cancel_all() give no model at once. Thread-safe.
  [[nodiscard]] engine::RefitLauncher launcher();
  // Thread-safe; idempotent.
  void cancel_all();
  [[nodiscard]] bool cancelled() const { return cancel_->load(); }

  struct Promised;  // one fit's result, fulfilled once (by the fit or by cancel_all)

 private:
  std::shared_ptr<std::atomic<bool>> cancel_;
  std::mutex mutex_;
  std::vector<std::weak_ptr<Promised>> pending_;
};

}  // namespace markerfill::server
