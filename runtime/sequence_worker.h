#pragma once
// A thread that works through a sequence of items in order, one at a time:
// the Retargeter's analysis of committed frames (the significance stage is
// sequential in frame order: object ids persist from frame to frame), so the
// caller's thread can solve and render meanwhile; and its render of eye 1
// beside the caller's render of eye 0. The items' data lives with
// the caller, in fixed storage; the worker only counts them, so nothing
// allocates per item. Every item is analysed on this one thread in the same
// order as it would be inline, so the bits are the same at any thread count.
// (Items are run with a ProjectScope: their allocations are counted.)
//
// post() never waits; wait_for(n) waits only for items already posted, which
// is bounded work, so nothing blocks forever.
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <thread>

#include "platform/status.h"

namespace sr {

class SequenceWorker {
 public:
  SequenceWorker() = default;
  ~SequenceWorker();
  SequenceWorker(const SequenceWorker&) = delete;
  SequenceWorker& operator=(const SequenceWorker&) = delete;

  // Starts the thread, named `name` (platform/thread_name.h); `work(n)` runs
  // item n (0, 1, 2, ... in order).
  Status start(const char* name, std::function<void(int64_t)> work);
  // One more item: item posted() - 1.
  void post();
  int64_t posted() const { return posted_; }  // the caller's thread only
  // Items finished: 0 .. done() - 1.
  int64_t done();
  // Waits until done() > n (n < posted()).
  void wait_for(int64_t n);
  // Waits for every item posted, then numbers items from 0 again.
  void drain_and_restart();

 private:
  void run();

  std::function<void(int64_t)> work_;
  int64_t posted_ = 0;  // written by the caller only, under mutex_
  int64_t done_ = 0;    // written by the worker only, under mutex_
  bool quit_ = false;
  std::mutex mutex_;
  std::condition_variable wake_, finished_;
  std::thread thread_;
};

}  // namespace sr
