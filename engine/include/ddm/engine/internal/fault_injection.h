// A test seam: makes DeformableModel::Step throw at a chosen stage, so that tests can check
// that a failed step leaves the model exactly as it was (the strong guarantee). Not for
// production use; nothing sets it outside tests.
#ifndef DDM_ENGINE_INTERNAL_FAULT_INJECTION_H_
#define DDM_ENGINE_INTERNAL_FAULT_INJECTION_H_

namespace ddm::engine::internal {

// The stages of an iteration at which an injected fault can strike (after each step's work).
enum class StepStage {
  kNone = 0,
  kAfterOmega,      // The moved cells are indexed (the old vertices are at their new places).
  kAfterDelaunay,   // The next triangulation is built.
  kAfterLabelling,  // ... and labelled.
  kAfterSwap,       // It has replaced the old one.
  kAfterCleanup,    // Useless vertices are removed.
  kInReindex,       // The interface mesh is being extracted.
  // A thread inserting points in parallel (threads > 1, TBB), holding its conflict zone's locks.
  kInParallelInsert,
};

// The next Step()s throw std::runtime_error at `stage` (kNone: never). Process-wide.
void FailStepAtForTesting(StepStage stage);

}  // namespace ddm::engine::internal

#endif  // DDM_ENGINE_INTERNAL_FAULT_INJECTION_H_
