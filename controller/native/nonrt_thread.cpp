#include "nonrt_thread.hpp"

#include "errors.hpp"

namespace wbc {

NonRtThread::~NonRtThread() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void NonRtThread::post(Job job) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (posted_) throw Error("a snapshot is already being computed: wait for it before starting the next one");
    job_ = std::move(job);
    posted_ = true;
    running_ = false;
    finished_ = false;
    result_.reset();
    error_ = nullptr;
    if (!thread_.joinable()) thread_ = std::thread(&NonRtThread::run, this);
  }
  wake_.notify_one();
}

SnapshotPtr NonRtThread::wait() {
  std::unique_lock<std::mutex> lock(mutex_);
  if (!posted_) throw Error("no snapshot is being computed: start one first");
  done_.wait(lock, [this] { return finished_; });
  posted_ = false;
  finished_ = false;
  if (error_) {
    std::exception_ptr error = error_;
    error_ = nullptr;
    std::rethrow_exception(error);
  }
  return std::move(result_);
}

bool NonRtThread::pending() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return posted_;
}

void NonRtThread::run() {
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    wake_.wait(lock, [this] { return stop_ || (posted_ && !running_ && !finished_); });
    if (posted_ && !running_ && !finished_) {
      running_ = true;
      Job job = std::move(job_);
      lock.unlock();
      SnapshotPtr result;
      std::exception_ptr error;
      try {
        result = job();
      } catch (...) {
        error = std::current_exception();
      }
      lock.lock();
      result_ = std::move(result);
      error_ = error;
      running_ = false;
      finished_ = true;
      done_.notify_all();
      continue;
    }
    if (stop_) return;
  }
}

}  // namespace wbc
