#pragma once
// A second thread for the Retargeter's render: while the caller renders
// output eye 0, this thread renders eye 1 (each eye has its own Renderer,
// which the renderer allows on different threads). Each eye's pixels depend
// only on its own source, mesh and renderer, so the bits are the same at any
// thread count; the frame time drops by about one eye's render.
//
// Embedded discipline: the thread starts in open and is joined in the
// destructor; a job is a few pointers in a fixed slot (nothing allocates per
// frame); post() never waits, wait() waits only for the job posted, which is
// bounded work (a render), so nothing blocks forever.
#include <condition_variable>
#include <mutex>
#include <thread>

#include "runtime/image.h"
#include "runtime/mesh.h"
#include "runtime/render.h"
#include "runtime/status.h"

namespace sr {

class RenderWorker {
 public:
  RenderWorker() = default;
  ~RenderWorker();
  RenderWorker(const RenderWorker&) = delete;
  RenderWorker& operator=(const RenderWorker&) = delete;

  // Starts the thread; an error when the system has none to give.
  Status start();
  // Renders on the worker, as Renderer::render(source, display, mesh, out,
  // stats) would; one job at a time (wait() before the next post()).
  void post(Renderer* renderer, const Image420* source, Size source_display, const WarpMesh* mesh, Image420* out);
  // Waits for the posted job; its status and stats.
  Status wait(RenderStats* stats);

 private:
  void run();

  struct Job {
    Renderer* renderer = nullptr;
    const Image420* source = nullptr;
    Size source_display;
    const WarpMesh* mesh = nullptr;
    Image420* out = nullptr;
    RenderStats stats;
    Status status;
  };
  Job job_;
  bool posted_ = false, done_ = false, quit_ = false;
  std::mutex mutex_;
  std::condition_variable wake_, finished_;
  std::thread thread_;
};

}  // namespace sr
