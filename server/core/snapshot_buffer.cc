// SnapshotBuffer: latest-value slot with wake-ups.
#include "snapshot_buffer.h"

#include <vector>

namespace ddm::server {

void SnapshotBuffer::Publish(std::shared_ptr<const SnapshotEntry> entry) {
  Replace(std::move(entry));
  Wake();
}

void SnapshotBuffer::Replace(std::shared_ptr<const SnapshotEntry> entry) {
  absl::MutexLock lock(&mu_);
  latest_ = std::move(entry);
}

void SnapshotBuffer::Wake() {
  std::vector<Waker> wakers;
  std::shared_ptr<const SnapshotEntry> latest;
  bool closed;
  {
    absl::MutexLock lock(&mu_);
    latest = latest_;
    closed = closed_;
    for (auto& [handle, waker] : wakers_) wakers.push_back(waker);
  }
  for (const Waker& w : wakers) w(latest, closed);
}

std::shared_ptr<const SnapshotEntry> SnapshotBuffer::Latest() const {
  absl::MutexLock lock(&mu_);
  return latest_;
}

void SnapshotBuffer::Close() {
  std::vector<Waker> wakers;
  std::shared_ptr<const SnapshotEntry> latest;
  {
    absl::MutexLock lock(&mu_);
    closed_ = true;
    latest = latest_;
    for (auto& [handle, waker] : wakers_) wakers.push_back(waker);
  }
  for (const Waker& w : wakers) w(latest, true);
}

bool SnapshotBuffer::closed() const {
  absl::MutexLock lock(&mu_);
  return closed_;
}

uint64_t SnapshotBuffer::Subscribe(Waker waker, bool topology) {
  uint64_t h;
  std::shared_ptr<const SnapshotEntry> latest;
  bool closed;
  {
    absl::MutexLock lock(&mu_);
    h = next_handle_++;
    wakers_[h] = waker;
    if (topology) topology_handles_.insert(h);
    latest = latest_;
    closed = closed_;
  }
  waker(latest, closed);
  return h;
}

void SnapshotBuffer::Unsubscribe(uint64_t handle) {
  absl::MutexLock lock(&mu_);
  wakers_.erase(handle);
  topology_handles_.erase(handle);
}

bool SnapshotBuffer::WantsTopology() const {
  absl::MutexLock lock(&mu_);
  return !topology_handles_.empty();
}

int SnapshotBuffer::num_subscribers() const {
  absl::MutexLock lock(&mu_);
  return static_cast<int>(wakers_.size());
}

std::shared_ptr<const SnapshotEntry> SnapshotBuffer::WaitFor(int64_t from,
                                                             absl::Duration timeout) const {
  absl::MutexLock lock(&mu_);
  auto ready = [&]() ABSL_SHARED_LOCKS_REQUIRED(mu_) {
    return closed_ || (latest_ && (latest_->iteration() >= from || latest_->final));
  };
  mu_.AwaitWithTimeout(absl::Condition(&ready), timeout);
  if (closed_ || !latest_ || !(latest_->iteration() >= from || latest_->final)) return nullptr;
  return latest_;
}

}  // namespace ddm::server
