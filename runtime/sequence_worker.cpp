#include "runtime/sequence_worker.h"

#include <system_error>

#include "platform/alloc_counter.h"
#include "platform/thread_name.h"

namespace sr {

SequenceWorker::~SequenceWorker() {
  if (!thread_.joinable()) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    quit_ = true;
  }
  wake_.notify_one();
  thread_.join();
}

Status SequenceWorker::start(const char* name, std::function<void(int64_t)> work) {
  if (thread_.joinable()) return internal_error(std::string("the ") + name + " thread is already started");
  work_ = std::move(work);
  try {
    thread_ = platform::start_named_thread(name, [this] { run(); });
  } catch (const std::system_error& e) {
    return Status(StatusCode::kNoMemory, std::string("cannot start the ") + name + " thread: " + e.what());
  }
  return Status::ok();
}

void SequenceWorker::post() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++posted_;
  }
  wake_.notify_one();
}

int64_t SequenceWorker::done() {
  std::lock_guard<std::mutex> lock(mutex_);
  return done_;
}

void SequenceWorker::wait_for(int64_t n) {
  std::unique_lock<std::mutex> lock(mutex_);
  finished_.wait(lock, [&] { return done_ > n; });
}

void SequenceWorker::drain_and_restart() {
  std::unique_lock<std::mutex> lock(mutex_);
  finished_.wait(lock, [&] { return done_ == posted_; });
  posted_ = done_ = 0;
}

void SequenceWorker::run() {
  // The work is project code: its allocations are counted (alloc_counter.h).
  platform::ProjectScope scope;
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    wake_.wait(lock, [this] { return done_ < posted_ || quit_; });
    if (quit_) return;
    const int64_t item = done_;
    lock.unlock();
    work_(item);
    lock.lock();
    done_ = item + 1;
    finished_.notify_all();
  }
}

}  // namespace sr
