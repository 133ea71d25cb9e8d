// SnapshotBuffer: latest-value slot with wake-ups.
#include "snapshot_buffer.h"

namespace ddm::server {

void SnapshotBuffer::Publish(std::shared_ptr<const SnapshotEntry> entry) {
  absl::MutexLock lock(&mu_);
  latest_ = std::move(entry);
  for (auto& [handle, waker] : wakers_) waker();
}

std::shared_ptr<const SnapshotEntry> SnapshotBuffer::Latest() const {
  absl::MutexLock lock(&mu_);
  return latest_;
}

void SnapshotBuffer::Close() {
  absl::MutexLock lock(&mu_);
  closed_ = true;
  for (auto& [handle, waker] : wakers_) waker();
}

bool SnapshotBuffer::closed() const {
  absl::MutexLock lock(&mu_);
  return closed_;
}

uint64_t SnapshotBuffer::Subscribe(Waker waker) {
  absl::MutexLock lock(&mu_);
  const uint64_t h = next_handle_++;
  wakers_[h] = std::move(waker);
  return h;
}

void SnapshotBuffer::Unsubscribe(uint64_t handle) {
  absl::MutexLock lock(&mu_);
  wakers_.erase(handle);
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
