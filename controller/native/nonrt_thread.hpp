// The non-RT thread of the paper's two-thread structure (section III-B-2, Fig. 2), as a worker the caller
// hands one snapshot at a time: post() starts the job and returns at once, wait() blocks (on a condition
// variable, never spinning) until its result is there. Lock-step runs use it to compute the snapshot of
// q_{k+1} while the caller records tick k: the same function on the same input, so the same snapshot.
#pragma once

#include <condition_variable>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>

#include "snapshot.hpp"

namespace wbc {

class NonRtThread {
 public:
  using Job = std::function<SnapshotPtr()>;

  NonRtThread() = default;
  ~NonRtThread();  // stops and joins the thread (a pending job finishes first)
  NonRtThread(const NonRtThread&) = delete;
  NonRtThread& operator=(const NonRtThread&) = delete;

  // Start `job` on the thread (started on the first post). Throws Error if a job is still unclaimed.
  void post(Job job);
  // The posted job's snapshot, once it is done; rethrows the job's exception. Throws Error if none posted.
  SnapshotPtr wait();
  bool pending() const;

 private:
  void run();

  mutable std::mutex mutex_;
  std::condition_variable wake_;  // a job posted, or stop
  std::condition_variable done_;  // a result (or an exception) is there
  std::thread thread_;
  Job job_;
  SnapshotPtr result_;
  std::exception_ptr error_;
  bool posted_ = false;    // a job was posted and its result not yet claimed by wait()
  bool running_ = false;   // the thread holds the job
  bool finished_ = false;  // result_ or error_ is set
  bool stop_ = false;
};

}  // namespace wbc
