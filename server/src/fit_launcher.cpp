#include "markerfill/server/fit_launcher.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <exception>
#include <future>
#include <optional>
#include <system_error>
#include <thread>

#include "markerfill/engine/stream_refit.hpp"

namespace markerfill::server {

using FitResult = std::optional<engine::SubspaceModel>;

struct FitLauncher::Promised {
  std::mutex mutex;
  bool fulfilled = false;
  std::promise<FitResult> promise;

  void fulfil(FitResult value) {
    const std::lock_guard<std::mutex> lock(mutex);
    if (fulfilled) return;
    fulfilled = true;
    promise.set_value(std::move(value));
  }
  void fail(std::exception_ptr error) {
    const std::lock_guard<std::mutex> lock(mutex);
    if (fulfilled) return;
    fulfilled = true;
    promise.set_exception(std::move(error));
  }
};

FitLauncher::FitLauncher() : cancel_(std::make_shared<std::atomic<bool>>(false)) {}

// Refits at a lower scheduling priority (nice +10: on a busy machine the socket thread wins
// the cores, and a refit that is late only postpones its swap). The first fit of each filler
// (each copy of the launcher; a filler makes it first) keeps the daemon's priority: until it
// lands there is no subspace fill at all, and at nice +10 beside a saturated socket thread it
// took longer than a 20 000-frame max-rate run (markerfill_bench_daemon, "max rate, 50
// markers": model v1 only at end of stream).
engine::RefitLauncher FitLauncher::launcher() {
  return [this, first = true](std::function<FitResult()> fit) mutable {
    const int nice = first ? 0 : 10;
    first = false;
    auto promised = std::make_shared<Promised>();
    std::future<FitResult> future = promised->promise.get_future();
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      std::erase_if(pending_, [](const std::weak_ptr<Promised>& p) { return p.expired(); });
      if (cancel_->load()) {
        promised->fulfil(std::nullopt);
        return future;
      }
      pending_.push_back(promised);
    }
    try {
      std::thread([promised, fit, cancel = cancel_, nice]() {
        if (nice != 0) (void)setpriority(PRIO_PROCESS, static_cast<id_t>(::gettid()), nice);
        const engine::ScopedRefitCancel scope(cancel.get());
        try {
          promised->fulfil(fit());
        } catch (...) {
          promised->fail(std::current_exception());
        }
      }).detach();
    } catch (const std::system_error&) {
      // No thread available: the filler runs the fit inline when it needs the result.
      return std::async(std::launch::deferred, [fit = std::move(fit), cancel = cancel_]() {
        const engine::ScopedRefitCancel scope(cancel.get());
        return fit();
      });
    }
    return future;
  };
}

void FitLauncher::cancel_all() {
  cancel_->store(true);
  std::vector<std::shared_ptr<Promised>> pending;
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    for (const std::weak_ptr<Promised>& p : pending_) {
      if (std::shared_ptr<Promised> live = p.lock()) pending.push_back(std::move(live));
    }
    pending_.clear();
  }
  for (const std::shared_ptr<Promised>& p : pending) p->fulfil(std::nullopt);
}

}  // namespace markerfill::server
