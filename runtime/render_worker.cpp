#include "runtime/render_worker.h"

#include <system_error>

namespace sr {

RenderWorker::~RenderWorker() {
  if (!thread_.joinable()) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    quit_ = true;
  }
  wake_.notify_one();
  thread_.join();
}

Status RenderWorker::start() {
  if (thread_.joinable()) return Status::ok();
  try {
    thread_ = std::thread([this] { run(); });
  } catch (const std::system_error& e) {
    return Status(StatusCode::kNoMemory, std::string("cannot start the render thread: ") + e.what());
  }
  return Status::ok();
}

void RenderWorker::post(Renderer* renderer, const Image420* source, Size source_display, const WarpMesh* mesh,
                        Image420* out) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    job_.renderer = renderer;
    job_.source = source;
    job_.source_display = source_display;
    job_.mesh = mesh;
    job_.out = out;
    posted_ = true;
    done_ = false;
  }
  wake_.notify_one();
}

Status RenderWorker::wait(RenderStats* stats) {
  std::unique_lock<std::mutex> lock(mutex_);
  finished_.wait(lock, [this] { return done_; });
  done_ = false;
  *stats = job_.stats;
  return std::move(job_.status);
}

void RenderWorker::run() {
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    wake_.wait(lock, [this] { return posted_ || quit_; });
    if (quit_) return;
    posted_ = false;
    // The caller does not touch the job until done_: render unlocked.
    Job& job = job_;
    lock.unlock();
    job.stats = RenderStats{};
    job.status = job.renderer->render(*job.source, job.source_display, *job.mesh, *job.out, &job.stats);
    lock.lock();
    done_ = true;
    finished_.notify_one();
  }
}

}  // namespace sr
