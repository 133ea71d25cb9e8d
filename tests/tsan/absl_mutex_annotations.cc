// ThreadSanitizer build only: makes absl::Mutex and absl::CondVar visible to TSan.
// Debian's Abseil is not built with TSan, so its futex-based Mutex creates no happens-before edge
// that TSan can see and every access it guards is reported as a race. This file interposes the
// public lock entry points (an executable's definitions win over libabsl_synchronization.so's),
// calls the library's own function through dlsym(RTLD_NEXT) and adds __tsan_acquire after a lock
// is taken and __tsan_release before it is given up; conditions (evaluated by whichever thread
// holds the mutex) acquire and release around their evaluation. Locking itself is unchanged.
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <absl/base/options.h>
#include <absl/synchronization/mutex.h>
#include <absl/time/time.h>
#include <dlfcn.h>
#include <sanitizer/tsan_interface.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

static_assert(ABSL_OPTION_USE_INLINE_NAMESPACE == 1,
              "the mangled names below assume Abseil's inline namespace (as Debian builds it)");

namespace {

#define DDM_STR2(x) #x
#define DDM_STR(x) DDM_STR2(x)

// The library's definition of `absl::<ns>::<member>`, given the member's mangled tail (class and
// function, as `nm -D libabsl_synchronization.so` prints them after the namespace). Aborts if it
// is missing: the shim would otherwise drop the lock.
void* Next(const char* tail) {
  const char* ns = DDM_STR(ABSL_OPTION_INLINE_NAMESPACE_NAME);
  const std::string name = "_ZN4absl" + std::to_string(std::strlen(ns)) + ns + tail;
  void* f = dlsym(RTLD_NEXT, name.c_str());
  if (f == nullptr) {
    std::fprintf(stderr, "absl_mutex_annotations: %s not found\n", name.c_str());
    std::abort();
  }
  return f;
}

void Acquire(absl::Mutex* mu) { __tsan_acquire(mu); }
void Release(absl::Mutex* mu) { __tsan_release(mu); }

// A condition evaluated under `mu` by whichever thread holds it (the waiter, or a thread that is
// unlocking): the evaluation acquires what the previous holder released.
struct Annotated {
  const absl::Condition* cond;
  absl::Mutex* mu;
  static bool Eval(void* self) {
    // The annotation itself lives on the waiter's stack and is read here by the thread that
    // unlocks (absl evaluates a waiter's condition then): its construction happens before.
    __tsan_acquire(self);
    auto* a = static_cast<Annotated*>(self);
    Acquire(a->mu);
    const bool met = a->cond->Eval();
    Release(a->mu);
    return met;
  }
};

}  // namespace

// Members take `this` first in the Itanium C++ ABI, so each is called as a plain function.
#define DDM_NEXT(type, tail) static const auto next = reinterpret_cast<type>(Next(tail))

namespace absl {
ABSL_NAMESPACE_BEGIN

void Mutex::Lock() {
  DDM_NEXT(void (*)(Mutex*), "5Mutex4LockEv");
  next(this);
  Acquire(this);
}
void Mutex::ReaderLock() {
  DDM_NEXT(void (*)(Mutex*), "5Mutex10ReaderLockEv");
  next(this);
  Acquire(this);
}
bool Mutex::TryLock() {
  DDM_NEXT(bool (*)(Mutex*), "5Mutex7TryLockEv");
  const bool locked = next(this);
  if (locked) Acquire(this);
  return locked;
}
bool Mutex::ReaderTryLock() {
  DDM_NEXT(bool (*)(Mutex*), "5Mutex13ReaderTryLockEv");
  const bool locked = next(this);
  if (locked) Acquire(this);
  return locked;
}
void Mutex::Unlock() {
  DDM_NEXT(void (*)(Mutex*), "5Mutex6UnlockEv");
  Release(this);
  next(this);
}
void Mutex::ReaderUnlock() {
  DDM_NEXT(void (*)(Mutex*), "5Mutex12ReaderUnlockEv");
  Release(this);
  next(this);
}
void Mutex::LockWhen(const Condition& cond) {
  DDM_NEXT(void (*)(Mutex*, const Condition&), "5Mutex8LockWhenERKNS0_9ConditionE");
  Annotated a{&cond, this};
  __tsan_release(&a);
  const Condition annotated_cond(&Annotated::Eval, static_cast<void*>(&a));
  next(this, annotated_cond);
  Acquire(this);
}
void Mutex::ReaderLockWhen(const Condition& cond) {
  DDM_NEXT(void (*)(Mutex*, const Condition&), "5Mutex14ReaderLockWhenERKNS0_9ConditionE");
  Annotated a{&cond, this};
  __tsan_release(&a);
  const Condition annotated_cond(&Annotated::Eval, static_cast<void*>(&a));
  next(this, annotated_cond);
  Acquire(this);
}
bool Mutex::LockWhenWithTimeout(const Condition& cond, Duration timeout) {
  DDM_NEXT(bool (*)(Mutex*, const Condition&, Duration),
           "5Mutex19LockWhenWithTimeoutERKNS0_9ConditionENS0_8DurationE");
  Annotated a{&cond, this};
  __tsan_release(&a);
  const Condition annotated_cond(&Annotated::Eval, static_cast<void*>(&a));
  const bool met = next(this, annotated_cond, timeout);
  Acquire(this);  // held on return either way
  return met;
}
bool Mutex::ReaderLockWhenWithTimeout(const Condition& cond, Duration timeout) {
  DDM_NEXT(bool (*)(Mutex*, const Condition&, Duration),
           "5Mutex25ReaderLockWhenWithTimeoutERKNS0_9ConditionENS0_8DurationE");
  Annotated a{&cond, this};
  __tsan_release(&a);
  const Condition annotated_cond(&Annotated::Eval, static_cast<void*>(&a));
  const bool met = next(this, annotated_cond, timeout);
  Acquire(this);
  return met;
}
bool Mutex::LockWhenWithDeadline(const Condition& cond, Time deadline) {
  DDM_NEXT(bool (*)(Mutex*, const Condition&, Time),
           "5Mutex20LockWhenWithDeadlineERKNS0_9ConditionENS0_4TimeE");
  Annotated a{&cond, this};
  __tsan_release(&a);
  const Condition annotated_cond(&Annotated::Eval, static_cast<void*>(&a));
  const bool met = next(this, annotated_cond, deadline);
  Acquire(this);
  return met;
}
bool Mutex::ReaderLockWhenWithDeadline(const Condition& cond, Time deadline) {
  DDM_NEXT(bool (*)(Mutex*, const Condition&, Time),
           "5Mutex26ReaderLockWhenWithDeadlineERKNS0_9ConditionENS0_4TimeE");
  Annotated a{&cond, this};
  __tsan_release(&a);
  const Condition annotated_cond(&Annotated::Eval, static_cast<void*>(&a));
  const bool met = next(this, annotated_cond, deadline);
  Acquire(this);
  return met;
}
void Mutex::Await(const Condition& cond) {
  DDM_NEXT(void (*)(Mutex*, const Condition&), "5Mutex5AwaitERKNS0_9ConditionE");
  Annotated a{&cond, this};
  __tsan_release(&a);
  const Condition annotated_cond(&Annotated::Eval, static_cast<void*>(&a));
  Release(this);
  next(this, annotated_cond);
  Acquire(this);
}
bool Mutex::AwaitWithTimeout(const Condition& cond, Duration timeout) {
  DDM_NEXT(bool (*)(Mutex*, const Condition&, Duration),
           "5Mutex16AwaitWithTimeoutERKNS0_9ConditionENS0_8DurationE");
  Annotated a{&cond, this};
  __tsan_release(&a);
  const Condition annotated_cond(&Annotated::Eval, static_cast<void*>(&a));
  Release(this);
  const bool met = next(this, annotated_cond, timeout);
  Acquire(this);
  return met;
}
bool Mutex::AwaitWithDeadline(const Condition& cond, Time deadline) {
  DDM_NEXT(bool (*)(Mutex*, const Condition&, Time),
           "5Mutex17AwaitWithDeadlineERKNS0_9ConditionENS0_4TimeE");
  Annotated a{&cond, this};
  __tsan_release(&a);
  const Condition annotated_cond(&Annotated::Eval, static_cast<void*>(&a));
  Release(this);
  const bool met = next(this, annotated_cond, deadline);
  Acquire(this);
  return met;
}
void CondVar::Wait(Mutex* mu) {
  DDM_NEXT(void (*)(CondVar*, Mutex*), "7CondVar4WaitEPNS0_5MutexE");
  Release(mu);
  next(this, mu);
  Acquire(mu);
}
bool CondVar::WaitWithTimeout(Mutex* mu, Duration timeout) {
  DDM_NEXT(bool (*)(CondVar*, Mutex*, Duration),
           "7CondVar15WaitWithTimeoutEPNS0_5MutexENS0_8DurationE");
  Release(mu);
  const bool timed_out = next(this, mu, timeout);
  Acquire(mu);
  return timed_out;
}
bool CondVar::WaitWithDeadline(Mutex* mu, Time deadline) {
  DDM_NEXT(bool (*)(CondVar*, Mutex*, Time), "7CondVar16WaitWithDeadlineEPNS0_5MutexENS0_4TimeE");
  Release(mu);
  const bool timed_out = next(this, mu, deadline);
  Acquire(mu);
  return timed_out;
}

ABSL_NAMESPACE_END
}  // namespace absl
