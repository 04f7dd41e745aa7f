#include "markerfill/server/stream_builder.hpp"

#include <sys/eventfd.h>
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <new>
#include <optional>
#include <utility>

namespace markerfill::server {
namespace {

std::int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

}  // namespace

StreamBuilder::StreamBuilder()
    : event_fd_(::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC)), worker_([this] { work(); }) {}

StreamBuilder::~StreamBuilder() {
  {
    const std::lock_guard lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  worker_.join();
  if (event_fd_ >= 0) ::close(event_fd_);
}

void StreamBuilder::submit(Job job) {
  {
    const std::lock_guard lock(mutex_);
    jobs_.push_back(std::move(job));
    ++outstanding_;
  }
  wake_.notify_one();
}

void StreamBuilder::retire(std::unique_ptr<engine::StreamingFiller> filler) {
  if (!filler) return;
  {
    const std::lock_guard lock(mutex_);
    retired_.push_back(std::move(filler));
  }
  wake_.notify_one();
}

std::vector<StreamBuilder::Built> StreamBuilder::take_done() {
  if (event_fd_ >= 0) {
    std::uint64_t count = 0;
    (void)!::read(event_fd_, &count, sizeof count);
  }
  std::vector<Built> done;
  const std::lock_guard lock(mutex_);
  done.swap(done_);
  outstanding_ -= done.size();
  return done;
}

std::size_t StreamBuilder::outstanding() const {
  const std::lock_guard lock(mutex_);
  return outstanding_;
}

void StreamBuilder::work() {
  // A build that is late only delays its own stream: the socket thread wins the cores.
  (void)setpriority(PRIO_PROCESS, static_cast<id_t>(::gettid()), 10);
  std::unique_lock lock(mutex_);
  while (true) {
    wake_.wait(lock, [this] { return stop_ || !jobs_.empty() || !retired_.empty(); });
    if (stop_) break;
    std::vector<std::unique_ptr<engine::StreamingFiller>> retired;
    retired.swap(retired_);
    std::optional<Job> job;
    if (!jobs_.empty()) {
      job = std::move(jobs_.front());
      jobs_.pop_front();
    }
    lock.unlock();
    retired.clear();  // destructors may wait for a refit
    if (job) {
      Built built;
      built.id = job->id;
      built.stream = std::move(job->stream);
      const std::int64_t start_ns = steady_ns();
      try {
        built.filler = std::make_unique<engine::StreamingFiller>(
            job->coordinates, std::move(job->options), std::move(job->launcher));
      } catch (const std::bad_alloc&) {
        built.error = "out_of_memory";
      } catch (const std::exception& error) {
        built.error = error.what();
      }
      built.build_ns = steady_ns() - start_ns;
      lock.lock();
      done_.push_back(std::move(built));
      lock.unlock();
      if (event_fd_ >= 0) {
        const std::uint64_t one = 1;
        (void)!::write(event_fd_, &one, sizeof one);
      }
    }
    lock.lock();
  }
  // Destroyed under no lock: a retired filler's destructor may wait for its refit.
  std::vector<std::unique_ptr<engine::StreamingFiller>> retired;
  retired.swap(retired_);
  std::vector<Built> done;
  done.swap(done_);
  jobs_.clear();
  lock.unlock();
}

}  // namespace markerfill::server
