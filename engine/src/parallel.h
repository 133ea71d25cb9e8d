// Splitting one step's loops over the threads a model may use: contiguous chunks of an index
// range, one per thread. Results must not depend on the split; callers keep per-chunk state
// (walk hints, counters) and merge it in chunk order.
#ifndef DDM_ENGINE_SRC_PARALLEL_H_
#define DDM_ENGINE_SRC_PARALLEL_H_

#include <algorithm>
#include <cstddef>
#include <exception>
#include <thread>
#include <vector>

#ifdef DDM_HAVE_TBB
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/partitioner.h>
#endif

namespace ddm::engine::internal {

// Below this many items a thread is not worth starting (that costs about 20 µs; an item, a
// circumcentre's walk or a vertex's image samples, about 0.3 µs).
inline constexpr size_t kMinItemsPerThread = 1024;

// The chunks `fn` is called with for n items on `threads` threads: min(threads, n / min) ≥ 1.
inline int ChunkCount(size_t n, int threads) {
  const size_t most = std::max<size_t>(1, n / kMinItemsPerThread);
  return static_cast<int>(std::clamp<size_t>(static_cast<size_t>(std::max(threads, 1)), 1, most));
}

// Calls fn(chunk, begin, end) for the ChunkCount(n, threads) contiguous chunks of [0, n), each on
// its own thread (with TBB: tasks of its thread pool, which the triangulation's parallel
// insertion uses too; else threads started here, chunk 0 on the caller's). An exception thrown
// by a chunk is rethrown here, once the chunks that started have finished.
template <typename Fn>
void ForEachChunk(size_t n, int threads, Fn&& fn) {
  const int chunks = ChunkCount(n, threads);
  if (chunks == 1) {
    fn(0, size_t{0}, n);
    return;
  }
#ifdef DDM_HAVE_TBB
  // One task per chunk (grain 1, never split): at most `chunks` threads work on it.
  tbb::parallel_for(
      tbb::blocked_range<int>(0, chunks, 1),
      [&](const tbb::blocked_range<int>& r) {
        for (int k = r.begin(); k != r.end(); ++k) fn(k, n * k / chunks, n * (k + 1) / chunks);
      },
      tbb::simple_partitioner());
#else
  std::vector<std::exception_ptr> errors(chunks);
  std::vector<std::thread> workers;
  workers.reserve(chunks - 1);
  const auto run = [&](int k) {
    try {
      fn(k, n * k / chunks, n * (k + 1) / chunks);
    } catch (...) {
      errors[k] = std::current_exception();
    }
  };
  int started = 1;
  try {
    for (; started < chunks; ++started) workers.emplace_back(run, started);
  } catch (...) {  // No thread to be had (std::system_error): the caller runs the rest.
  }
  run(0);
  for (int k = started; k < chunks; ++k) run(k);
  for (std::thread& w : workers) w.join();
  for (const std::exception_ptr& e : errors) {
    if (e) std::rethrow_exception(e);
  }
#endif
}

}  // namespace ddm::engine::internal

#endif  // DDM_ENGINE_SRC_PARALLEL_H_
