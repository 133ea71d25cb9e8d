// The Delaunay deformable model: initialisation, one iteration (paper §3.2, Fig. 4 a–f),
// snapshots and validity checks.
#include "ddm/engine/deformable_model.h"
#include "ddm/engine/internal/fault_injection.h"

#ifdef DDM_HAVE_TBB
#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/info.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>
#include <tbb/task_group.h>
#endif

#include <CGAL/Spatial_sort_traits_adapter_3.h>
#include <CGAL/Triangulation_utils_3.h>
#include <CGAL/property_map.h>
#include <CGAL/spatial_sort.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <iterator>
#include <numeric>
#include <optional>
#include <stdexcept>
#include <thread>
#include <unordered_set>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "cgal_types.h"
#include "ddm/engine/status_macros.h"
#include "hilbert_order.h"
#include "moved_domain.h"
#include "parallel.h"
#include "predicates.h"
#include "resampler.h"
#include "seeding.h"
#include "tet_voxels.h"

namespace ddm::engine {

using internal::CellHandle;
using internal::Delaunay;
using internal::kNoSlot;
using internal::Point;
using internal::ToPoint;
using internal::ToVec;
using internal::VertexHandle;
using internal::VertexInfo;

namespace {

using Clock = std::chrono::steady_clock;

// Points inserted or cells labelled between two polls of a construction's ShouldStop.
constexpr size_t kPollEvery = 16384;
// Points from which a build on several threads inserts them in parallel: below, the locks and
// the threads' hand-offs cost about what they save (CGAL's parallel insertion of points near
// spheres on 2 threads vs its sequential one: 5k points 1.0×, 9k 1.4×, 20k 1.7×, 80k 1.9×).
constexpr size_t kMinParallelInsert = 8192;
// The first points of a parallel build, inserted on one thread: a 3D triangulation to start
// from (CGAL's own parallel range insertion does the same).
constexpr size_t kSequentialPrefix = 100;
// Grid cells per axis of the spatial locks over the domain (CGAL's examples use 50).
constexpr int kLockGridCells = 50;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

absl::Status ValidateOptions(const ModelOptions& o) {
  const Box3& d = o.domain;
  if (!IsFinite(d.lo) || !IsFinite(d.hi)) {
    return absl::InvalidArgumentError("options.domain: coordinates must be finite");
  }
  if (!(d.lo.x < d.hi.x && d.lo.y < d.hi.y && d.lo.z < d.hi.z)) {
    return absl::InvalidArgumentError("options.domain: lo must be < hi on every axis");
  }
  if (o.sizing == nullptr) {
    if (!std::isfinite(o.edge_length) || o.edge_length <= 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("options.edge_length must be > 0 (got ", o.edge_length, ")"));
    }
    if (o.edge_length > d.Diagonal()) {
      return absl::InvalidArgumentError(absl::StrCat("options.edge_length (", o.edge_length,
                                                     ") is larger than the domain's diagonal (",
                                                     d.Diagonal(), ")"));
    }
  } else {
    const double h = o.sizing->MinEdgeLength();
    if (!std::isfinite(h) || h <= 0) {
      return absl::InvalidArgumentError("options.sizing: MinEdgeLength() must be > 0");
    }
  }
  if (!std::isfinite(o.min_edge_ratio) || o.min_edge_ratio <= 0) {
    return absl::InvalidArgumentError("options.min_edge_ratio must be > 0");
  }
  if (!std::isfinite(o.max_edge_ratio) || o.max_edge_ratio <= 2 * o.min_edge_ratio) {
    return absl::InvalidArgumentError(
        "options.max_edge_ratio must be > 2 * options.min_edge_ratio");
  }
  if (!std::isfinite(o.frame_margin) || o.frame_margin <= 0) {
    return absl::InvalidArgumentError("options.frame_margin must be > 0");
  }
  if (o.attribute_dim < 0 || o.attribute_dim > 64) {
    return absl::InvalidArgumentError("options.attribute_dim must be in [0, 64]");
  }
  if (!std::isfinite(o.seed_jitter) || o.seed_jitter < 0 || o.seed_jitter > 0.5) {
    return absl::InvalidArgumentError("options.seed_jitter must be in [0, 0.5]");
  }
  if (o.threads < 1 || o.threads > 256) {
    return absl::InvalidArgumentError("options.threads must be in [1, 256]");
  }
  return absl::OkStatus();
}

std::atomic<internal::StepStage> g_fail_at{internal::StepStage::kNone};

// Throws at `stage` when a test asked for it (internal/fault_injection.h).
void MaybeFail(internal::StepStage stage) {
  if (g_fail_at.load(std::memory_order_relaxed) == stage) {
    throw std::runtime_error(absl::StrCat("injected fault at stage ", static_cast<int>(stage)));
  }
}

}  // namespace

namespace internal {
void FailStepAtForTesting(StepStage stage) { g_fail_at.store(stage); }
}  // namespace internal

struct DeformableModel::Impl {
  ModelOptions options;
  std::shared_ptr<const SizingField> sizing;
  std::vector<Point> frame;  // Fixed frame points: slots 0..num_frame-1.
  uint32_t num_frame = 0;

  Delaunay tr;
  std::vector<VertexHandle> verts;  // By slot: frame first, then mesh order.
  std::vector<float> attributes;    // By mesh index.
  InterfaceMesh mesh;               // The interface of `tr`.
  uint64_t next_id = 0;
  int64_t iteration = 0;
  double time = 0.0;
  StepTimings timings;
  StepCounters counters;

  // Scratch, reused by every iteration.
  std::vector<Vec3> displacement;
  std::vector<Vec3> moved_mesh;  // Moved positions by mesh index.
  std::vector<Point> moved;      // Moved positions by slot of `tr`.
  internal::PointSample sample;
  internal::Resampler resampler;
  internal::MovedDomain omega;
  // The frame's own triangulation, made at the first Triangulate(): each iteration's starts
  // as a copy of it (a few thousand points not inserted again; 10-30 % of the points).
  std::unique_ptr<Delaunay> frame_tr;
  std::vector<Point> insert_points;  // Triangulate()'s input, reused across iterations.
  std::vector<VertexInfo> insert_infos;
  std::vector<size_t> insert_order;
#ifdef DDM_HAVE_TBB
  std::unique_ptr<internal::LockGrid> lock_grid;  // Over the domain; made at the first use.
  std::unique_ptr<tbb::task_arena> arena;         // options.threads threads.
  int arena_threads = 0;
#endif
  std::vector<CellHandle> cells;
  std::vector<VertexHandle> useless;
  std::vector<std::pair<Point, CellHandle>> queries;
  std::vector<uint64_t> query_order, query_scratch;    // Hilbert key << 32 | query index.
  std::vector<internal::MovedDomain::Walker> walkers;  // Labelling's, one per chunk.
  std::vector<StepCounters> chunk_counters;
  std::vector<uint8_t> on_interface;  // By slot.
  // Reindex's spare buffers (swapped with verts, attributes, mesh).
  std::vector<VertexHandle> next_verts;
  std::vector<float> next_attributes;
  InterfaceMesh next_mesh;
  // Reindex's triangles with their labels, to be sorted (capacity kept between iterations).
  std::vector<std::pair<std::array<uint32_t, 3>, std::array<int32_t, 2>>> next_triangles;
  std::vector<uint32_t> triangle_starts;  // Reindex's counting sort: per slot (capacity kept).

  explicit Impl(const ModelOptions& o) : options(o) {
    sizing = o.sizing ? o.sizing : std::make_shared<UniformSizing>(o.edge_length);
    const Box3& d = o.domain;
    const double m = o.frame_margin * d.Diagonal();
    // The hull: eight corners far outside the domain. Inside them, a jittered lattice of fixed
    // points on a box just outside the domain keeps the cells between the objects and the
    // frame small (cells reaching the far corners would be huge slivers, and an inverted one
    // would cover much of the domain's index of overlaps).
    for (uint32_t c = 0; c < 8; ++c) {
      frame.emplace_back((c & 1) ? d.hi.x + m : d.lo.x - m, (c & 2) ? d.hi.y + m : d.lo.y - m,
                         (c & 4) ? d.hi.z + m : d.lo.z - m);
    }
    const Vec3 e = d.Extent();
    const double h = sizing->MinEdgeLength();
    const double gap = std::max(2 * h, 0.02 * d.Diagonal());
    const double spacing = std::max(4 * h, std::max({e.x, e.y, e.z}) / 24);
    const Box3 b{d.lo - Vec3{gap, gap, gap}, d.hi + Vec3{gap, gap, gap}};
    const Vec3 be = b.Extent();
    const int n[3] = {std::max(1, static_cast<int>(std::ceil(be.x / spacing))),
                      std::max(1, static_cast<int>(std::ceil(be.y / spacing))),
                      std::max(1, static_cast<int>(std::ceil(be.z / spacing)))};
    uint64_t key = 0;
    for (int k = 0; k <= n[2]; ++k) {
      for (int j = 0; j <= n[1]; ++j) {
        for (int i = 0; i <= n[0]; ++i) {
          const bool face = i == 0 || j == 0 || k == 0 || i == n[0] || j == n[1] || k == n[2];
          if (!face) continue;
          // Jitter within the box's faces only (points stay outside the domain).
          const double u[3] = {static_cast<double>(i) / n[0], static_cast<double>(j) / n[1],
                               static_cast<double>(k) / n[2]};
          double p[3];
          const double lo[3] = {b.lo.x, b.lo.y, b.lo.z}, ext[3] = {be.x, be.y, be.z};
          const int idx[3] = {i, j, k};
          for (int a = 0; a < 3; ++a) {
            const bool on_face = idx[a] == 0 || idx[a] == n[a];
            const double jitter = on_face ? 0.0 : 0.2 * (internal::HashUnit(++key) - 0.5) / n[a];
            p[a] = lo[a] + ext[a] * (u[a] + jitter);
          }
          frame.emplace_back(p[0], p[1], p[2]);
        }
      }
    }
    num_frame = static_cast<uint32_t>(frame.size());
    next_id = num_frame;
  }

  // The Delaunay triangulation of the frame and `s` into the empty `out`, as CGAL's range
  // insertion builds it (spatial sort, then each point located from the previous one), polling
  // `stop` every kPollEvery points; vertex slots index the sample (num_frame + i), origins are
  // slots of the current triangulation. On several threads (options.threads, with TBB) large
  // samples are sorted and inserted in parallel: the same triangulation. False when stopped
  // (`out` then holds part of the points).
  bool Triangulate(const internal::PointSample& s, Delaunay* out, const ShouldStop& stop = {}) {
    if (!frame_tr) {
      // The frame alone, once (sequentially: its result is unique whatever builds it).
      auto t = std::make_unique<Delaunay>();
      VertexHandle hint;
      for (uint32_t c = 0; c < num_frame; ++c) {
        hint = t->insert(frame[c], hint);
        hint->info() = {c, c, c};
      }
      frame_tr = std::move(t);
    }
    // The sample's points go into a copy of it: the Delaunay triangulation of frame and sample
    // (unique, symbolically perturbed), as if all were inserted together.
    *out = *frame_tr;
    insert_points.clear();
    insert_infos.clear();
    for (size_t i = 0; i < s.positions.size(); ++i) {
      insert_points.push_back(ToPoint(s.positions[i]));
      insert_infos.push_back({s.ids[i], static_cast<uint32_t>(num_frame + i),
                              s.origins[i] == kNoSlot ? kNoSlot : num_frame + s.origins[i]});
    }
    insert_order.resize(insert_points.size());
    using Map = CGAL::Pointer_property_map<Point>::type;
    const CGAL::Spatial_sort_traits_adapter_3<internal::Kernel, Map> traits(
        CGAL::make_property_map(insert_points), out->geom_traits());
#ifdef DDM_HAVE_TBB
    if (options.threads > 1 && insert_order.size() >= kMinParallelInsert) {
      std::iota(insert_order.begin(), insert_order.end(), size_t{0});
      Arena().execute([&] {
        CGAL::spatial_sort<CGAL::Parallel_tag>(insert_order.begin(), insert_order.end(), traits);
      });
      const std::optional<bool> done = InsertInParallel(out, stop);
      if (done) return *done;
      // Coincident points: which of their ids survives is the sequential order's choice.
      *out = *frame_tr;
    }
#endif
    std::iota(insert_order.begin(), insert_order.end(), size_t{0});
    CGAL::spatial_sort<CGAL::Sequential_tag>(insert_order.begin(), insert_order.end(), traits);
    VertexHandle hint;
    for (size_t k = 0; k < insert_order.size(); ++k) {
      if (k % kPollEvery == kPollEvery - 1 && StopNow(stop)) return false;
      const size_t i = insert_order[k];
      hint = out->insert(insert_points[i], hint);
      if (hint != VertexHandle()) hint->info() = insert_infos[i];
    }
    return true;
  }

  // Runs `first` and `second`, which share no data, and returns when both have: with TBB and
  // several threads `first` as a task beside `second` (an exception of either is rethrown once
  // both are done; returns true), else one after the other (false).
  template <typename First, typename Second>
  bool BesideEachOther(First&& first, Second&& second) {
#ifdef DDM_HAVE_TBB
    if (options.threads > 1) {
      Arena().execute([&] {
        tbb::task_group group;
        group.run([&] { first(); });
        try {
          second();
        } catch (...) {
          try {
            group.wait();
          } catch (...) {  // The first's exception goes with the second's.
          }
          throw;
        }
        group.wait();
      });
      return true;
    }
#endif
    first();
    second();
    return false;
  }

#ifdef DDM_HAVE_TBB
  // The task arena of options.threads threads, at most the machine's (made again when they
  // change; TBB warns on stderr about an arena larger than its pool).
  tbb::task_arena& Arena() {
    const int threads = std::clamp(options.threads, 1, tbb::info::default_concurrency());
    if (!arena || arena_threads != threads) {
      arena = std::make_unique<tbb::task_arena>(threads);
      arena_threads = threads;
    }
    return *arena;
  }

  // Triangulate()'s insertion of insert_points in insert_order on options.threads threads: the
  // first points on this one, then the rest by TBB's tasks, each point's conflict zone locked on
  // a grid over the domain (CGAL's parallel range insertion, polling `stop` between rounds).
  // The result is the triangulation a sequential insertion builds (Delaunay, symbolically
  // perturbed: unique); only its cells are stored in another order, on which nothing
  // downstream depends. False when stopped; nullopt when two points coincide (a sequential
  // insertion keeps the id its order says; here the threads' race would).
  std::optional<bool> InsertInParallel(Delaunay* out, const ShouldStop& stop) {
    const size_t n = insert_order.size();
    VertexHandle hint;
    size_t k = 0;
    for (; k < n && (k < kSequentialPrefix || out->dimension() < 3); ++k) {
      const size_t i = insert_order[k];
      const VertexHandle v = out->insert(insert_points[i], hint);
      if (v->info().slot != kNoSlot) return std::nullopt;  // Not a new vertex.
      v->info() = insert_infos[i];
      hint = v;
    }
    if (!lock_grid) {
      const Box3& d = options.domain;  // Points outside count in its border cells.
      lock_grid = std::make_unique<internal::LockGrid>(
          CGAL::Bbox_3(d.lo.x, d.lo.y, d.lo.z, d.hi.x, d.hi.y, d.hi.z), kLockGridCells);
    }
    struct Unlock {  // The lock grid is set only while this runs (also when CGAL throws).
      Delaunay* t;
      std::unique_ptr<internal::LockGrid>* grid;
      ~Unlock() {
        t->set_lock_data_structure(nullptr);
        // After a throw a thread may have died holding locks it had not let go of yet: a
        // fresh grid next time, never one with cells nobody will release.
        if (std::uncaught_exceptions() > 0) grid->reset();
      }
    } unlock{out, &lock_grid};
    out->set_lock_data_structure(lock_grid.get());
    std::atomic<bool> coincident{false};
    tbb::enumerable_thread_specific<VertexHandle> hints(hint);
    const size_t round = kPollEvery * static_cast<size_t>(Arena().max_concurrency());
    auto insert_range = [&](const tbb::blocked_range<size_t>& r) {
      VertexHandle& h = hints.local();
      for (size_t j = r.begin(); j != r.end(); ++j) {
        const size_t i = insert_order[j];
        const Point& p = insert_points[i];
        while (true) {
          bool locked = false;
          VertexHandle v;
          try {
            if (out->try_lock_vertex(h) && out->try_lock_point(p)) {
              MaybeFail(internal::StepStage::kInParallelInsert);
              v = out->insert(p, h, &locked);
            }
          } catch (...) {
            out->unlock_all_elements();  // This thread's locks, before the exception leaves it.
            throw;
          }
          if (locked) {
            // Still under the zone's locks: a thread meeting this vertex again (a coincident
            // point) has to take them first.
            if (v->info().slot == kNoSlot) {
              v->info() = insert_infos[i];
            } else {
              coincident.store(true, std::memory_order_relaxed);
            }
            h = v;
          }
          out->unlock_all_elements();
          if (locked) break;
          std::this_thread::yield();  // Another thread holds part of the zone: let it go on.
        }
      }
    };
    while (k < n) {
      const size_t end = std::min(n, k + round);
      Arena().execute([&] { tbb::parallel_for(tbb::blocked_range<size_t>(k, end), insert_range); });
      k = end;
      if (coincident.load()) return std::nullopt;
      if (k < n && StopNow(stop)) return false;
    }
    return true;
  }
#endif

  // Cells with a frame vertex are background; the others get `label_at(x, cell)` where x is
  // their circumcentre projected onto the domain (cells near the box's faces have theirs
  // outside it, and the box's faces cut the objects that touch them).
  template <typename LabelFn>
  bool LabelCells(Delaunay* t, LabelFn&& label_at, const ShouldStop& stop = {}) {
    size_t n = 0;
    for (auto c = t->finite_cells_begin(); c != t->finite_cells_end(); ++c) {
      if (++n % kPollEvery == 0 && StopNow(stop)) return false;
      int32_t label = 0;
      bool frame_cell = false;
      for (int i = 0; i < 4; ++i) frame_cell |= c->vertex(i)->info().slot < num_frame;
      if (!frame_cell) {
        const Point cc = CGAL::circumcenter(c->vertex(0)->point(), c->vertex(1)->point(),
                                            c->vertex(2)->point(), c->vertex(3)->point());
        label = label_at(ToPoint(options.domain.Clamp(ToVec(cc))), c);
      }
      c->info().label = label;
    }
    return true;
  }

  // Labels the cells of `next` by Ω_{n+1} at their circumcentres (projected onto the domain).
  // Circumcentres are visited in Hilbert order, each walk starting where the previous one
  // ended, so that walks stay short (interior cells' circumcentres are far from their vertices).
  // The cells' circumcentres, their keys and the walks run on options.threads threads, in
  // contiguous chunks of the order; labels do not depend on the split (each point lies in one
  // place), and each chunk's first walk starts near its first query.
  void LabelByMovedDomain(Delaunay* next) {
    queries.clear();
    for (auto c = next->finite_cells_begin(); c != next->finite_cells_end(); ++c) {
      c->info().label = 0;
      queries.push_back({Point(), c});
    }
    // Query indices are packed in 32 bits below the keys (a server's vertex cap keeps the
    // cells far below); Step turns this into an error, leaving the model as it was.
    if (queries.size() > 0xffffffffu) throw std::length_error("more than 2^32 cells to label");
    const int threads = options.threads;
    static constexpr uint64_t kFrameCell = ~uint64_t{0} >> 32;  // Above every Hilbert key.
    query_order.resize(queries.size());
    internal::ForEachChunk(queries.size(), threads, [&](int, size_t begin, size_t end) {
      for (size_t i = begin; i < end; ++i) {
        const CellHandle c = queries[i].second;
        bool frame_cell = false;
        for (int k = 0; k < 4; ++k) frame_cell |= c->vertex(k)->info().slot < num_frame;
        uint64_t key = kFrameCell;
        if (!frame_cell) {
          const Point cc = CGAL::circumcenter(c->vertex(0)->point(), c->vertex(1)->point(),
                                              c->vertex(2)->point(), c->vertex(3)->point());
          const Vec3 x = options.domain.Clamp(ToVec(cc));
          queries[i].first = ToPoint(x);
          // Hilbert order in O(n): keys on a grid over the domain, then a radix sort.
          key = internal::HilbertIndex(internal::HilbertCell(x, options.domain),
                                       internal::kHilbertBits);
        }
        query_order[i] = key << 32 | i;
      }
    });
    // Frame cells stay background: out of the order before it is sorted.
    query_order.erase(std::remove_if(query_order.begin(), query_order.end(),
                                     [](uint64_t k) { return k >> 32 == kFrameCell; }),
                      query_order.end());
    internal::RadixSortByKey(&query_order, &query_scratch);
    const size_t num_queries = query_order.size();
    const int chunks = internal::ChunkCount(num_queries, threads);
    walkers.resize(chunks);
    chunk_counters.assign(chunks, StepCounters{});
    internal::ForEachChunk(num_queries, threads, [&](int chunk, size_t begin, size_t end) {
      CellHandle hint;
      for (size_t k = begin; k < end; ++k) {
        const auto& [x, c] = queries[query_order[k] & 0xffffffffu];
        if (hint == CellHandle()) {
          // Start from an old cell around the vertex that one of c's vertices came from.
          hint = verts[c->vertex(0)->info().origin]->cell();
          if (tr.is_infinite(hint)) hint = hint->neighbor(hint->index(tr.infinite_vertex()));
        }
        c->info().label = omega.LabelAt(x, &hint, &walkers[chunk], &chunk_counters[chunk]);
      }
    });
    for (const StepCounters& k : chunk_counters) {
      counters.ambiguous_queries += k.ambiguous_queries;
      counters.walk_steps += k.walk_steps;
      counters.walk_fallbacks += k.walk_fallbacks;
      counters.collisions += k.collisions;
    }
  }

  // Removes every non-frame vertex whose incident cells all carry one label; the cells that
  // fill its hole take that label, so the interface is unchanged.
  void RemoveUselessVertices() {
    // A vertex is useful iff it is on an interface facet: mark those in one pass over cells.
    // Slots index the point sample here (every vertex has its own).
    on_interface.assign(num_frame + sample.positions.size(), 0);
    for (auto c = tr.finite_cells_begin(); c != tr.finite_cells_end(); ++c) {
      const int32_t lc = c->info().label;
      for (int i = 0; i < 4; ++i) {
        const CellHandle n = c->neighbor(i);
        if (n->info().label == lc) continue;
        for (int k = 0; k < 4; ++k) {
          if (k != i) on_interface[c->vertex(k)->info().slot] = 1;
        }
      }
    }
    useless.clear();
    for (auto v = tr.finite_vertices_begin(); v != tr.finite_vertices_end(); ++v) {
      if (v->info().slot >= num_frame && !on_interface[v->info().slot]) useless.push_back(v);
    }
    for (const VertexHandle& v : useless) {
      const int32_t l = v->cell()->info().label;
      cells.clear();
      tr.remove_and_give_new_cells(v, std::back_inserter(cells));
      for (const CellHandle& c : cells) c->info().label = l;
    }
    counters.removed_vertices += static_cast<int64_t>(useless.size());
  }

  // Renumbers slots (frame, then non-frame vertices by id), permutes the attributes (given by
  // the old slot of each vertex) and extracts the interface mesh.
  // Builds the new mesh, attributes and vertex handles in spare buffers and swaps them in at the
  // end: until then the current ones are untouched (Step's strong guarantee), and the buffers
  // keep their capacity from one iteration to the next.
  void Reindex(const std::vector<float>& attributes_by_slot) {
    const int dim = options.attribute_dim;
    InterfaceMesh& mesh = next_mesh;
    std::vector<float>& attributes = next_attributes;
    std::vector<VertexHandle>& verts = next_verts;
    verts.assign(num_frame, VertexHandle());
    std::vector<VertexHandle> others;
    others.reserve(tr.number_of_vertices());
    for (auto v = tr.finite_vertices_begin(); v != tr.finite_vertices_end(); ++v) {
      if (v->info().slot < num_frame) {
        verts[v->info().id] = v;
      } else {
        others.push_back(v);
      }
    }
    std::sort(others.begin(), others.end(), [](const VertexHandle& a, const VertexHandle& b) {
      return a->info().id < b->info().id;
    });
    attributes.resize(others.size() * dim);
    mesh.ids.resize(others.size());
    mesh.positions.resize(others.size());
    for (size_t i = 0; i < others.size(); ++i) {
      const VertexHandle v = others[i];
      const uint32_t old = v->info().slot - num_frame;
      for (int k = 0; k < dim; ++k) attributes[i * dim + k] = attributes_by_slot[old * dim + k];
      v->info().slot = static_cast<uint32_t>(num_frame + i);
      mesh.ids[i] = v->info().id;
      mesh.positions[i] = ToVec(v->point());
      verts.push_back(v);
    }
    mesh.triangles.clear();
    mesh.triangle_labels.clear();
    next_triangles.clear();  // Not left empty by a call that threw (std::bad_alloc) midway.
    for (auto c = tr.finite_cells_begin(); c != tr.finite_cells_end(); ++c) {
      const int32_t lc = c->info().label;
      if (lc == 0) continue;
      for (int i = 0; i < 4; ++i) {
        const int32_t ln = c->neighbor(i)->info().label;
        if (ln >= lc) continue;
        // vertex_triple_index orders the facet with its normal into c; reversed, the normal
        // points into the neighbour, the front (lower) label.
        auto slot = [&](int k) {
          return c->vertex(CGAL::Triangulation_utils_3::vertex_triple_index(i, k))->info().slot -
                 num_frame;
        };
        std::array<uint32_t, 3> t = {slot(0), slot(2), slot(1)};
        // The smallest slot first, the orientation kept.
        std::rotate(t.begin(), std::min_element(t.begin(), t.end()), t.end());
        next_triangles.push_back({t, {ln, lc}});
      }
    }
    // In slot order, not the cells' (which depends on how the triangulation was built: a
    // resumed copy's would sum the triangles' contributions to a vertex in another order, and
    // differ in the last bits).
    // A counting sort by the first slot, then each vertex's few triangles by the other two.
    const size_t nt = next_triangles.size();
    triangle_starts.assign(others.size() + 1, 0);
    for (const auto& [t, labels] : next_triangles) ++triangle_starts[t[0] + 1];
    for (size_t v = 0; v < others.size(); ++v) triangle_starts[v + 1] += triangle_starts[v];
    mesh.triangles.resize(nt);
    mesh.triangle_labels.resize(nt);
    for (const auto& [t, labels] : next_triangles) {
      const uint32_t at = triangle_starts[t[0]]++;
      mesh.triangles[at] = t;
      mesh.triangle_labels[at] = labels;
    }
    // triangle_starts[v] is now the end of v's triangles: v's are [end(v − 1), end(v)).
    for (size_t v = 0, begin = 0; v < others.size(); begin = triangle_starts[v++]) {
      for (size_t a = begin + 1; a < triangle_starts[v]; ++a) {  // Insertion sort: a few each.
        for (size_t b = a; b > begin && mesh.triangles[b] < mesh.triangles[b - 1]; --b) {
          std::swap(mesh.triangles[b], mesh.triangles[b - 1]);
          std::swap(mesh.triangle_labels[b], mesh.triangle_labels[b - 1]);
        }
      }
    }
    next_triangles.clear();
    MaybeFail(internal::StepStage::kInReindex);
    std::swap(this->mesh, next_mesh);
    std::swap(this->attributes, next_attributes);
    std::swap(this->verts, next_verts);
  }

  absl::Status Initialize(const std::vector<Vec3>& points,
                          const std::function<int32_t(const Vec3&)>& label_at,
                          const ShouldStop& stop = {}) {
    const auto t0 = Clock::now();
    if (StopNow(stop)) return ConstructionStopped();
    sample.Clear();
    for (const Vec3& p : points) {
      sample.positions.push_back(p);
      sample.ids.push_back(next_id++);
      sample.origins.push_back(kNoSlot);
      for (int k = 0; k < options.attribute_dim; ++k) sample.attributes.push_back(0.0f);
    }
    try {
      if (!Triangulate(sample, &tr, stop)) return ConstructionStopped();
      if (!LabelCells(
              &tr, [&](const Point& cc, CellHandle) { return label_at(ToVec(cc)); }, stop)) {
        return ConstructionStopped();
      }
      if (StopNow(stop)) return ConstructionStopped();
      RemoveUselessVertices();
    } catch (const std::exception& e) {
      return absl::InternalError(absl::StrCat("triangulation failed: ", e.what()));
    }
    if (StopNow(stop)) return ConstructionStopped();
    Reindex(sample.attributes);
    timings = StepTimings{};
    timings.total = Seconds(t0, Clock::now());
    return absl::OkStatus();
  }

  // Rebuilds the triangulation of frame + state's points and labels its cells from the state.
  absl::Status Restore(const ModelState& state) {
    const size_t n = state.positions.size();
    const int dim = options.attribute_dim;
    if (state.ids.size() != n || state.attributes.size() != n * dim ||
        state.cell_labels.size() != state.cells.size()) {
      return absl::DataLossError("model state: array sizes do not match");
    }
    sample.Clear();
    for (size_t i = 0; i < n; ++i) {
      if (!IsFinite(state.positions[i]) || !options.domain.Contains(state.positions[i]) ||
          (i > 0 && state.ids[i] <= state.ids[i - 1]) || state.ids[i] < num_frame ||
          state.ids[i] >= state.next_id) {
        return absl::DataLossError(absl::StrCat("model state: bad vertex ", i));
      }
      sample.positions.push_back(state.positions[i]);
      sample.ids.push_back(state.ids[i]);
      sample.origins.push_back(kNoSlot);
    }
    sample.attributes = state.attributes;
    // Cells by their sorted vertex slots.
    absl::flat_hash_map<std::array<uint32_t, 4>, int32_t> labels;
    labels.reserve(state.cells.size());
    for (size_t c = 0; c < state.cells.size(); ++c) {
      std::array<uint32_t, 4> key = state.cells[c];
      for (uint32_t& v : key) {
        if (v >= n) return absl::DataLossError("model state: cell vertex out of range");
        v += num_frame;
      }
      std::sort(key.begin(), key.end());
      labels[key] = state.cell_labels[c];
    }
    size_t found = 0;
    try {
      Triangulate(sample, &tr);
      for (auto c = tr.finite_cells_begin(); c != tr.finite_cells_end(); ++c) {
        std::array<uint32_t, 4> key;
        for (int i = 0; i < 4; ++i) key[i] = c->vertex(i)->info().slot;
        std::sort(key.begin(), key.end());
        auto it = labels.find(key);
        c->info().label = it == labels.end() ? 0 : it->second;
        found += it != labels.end();
      }
    } catch (const std::exception& e) {
      return absl::InternalError(absl::StrCat("triangulation failed: ", e.what()));
    }
    if (found != labels.size() || tr.number_of_vertices() != num_frame + n) {
      return absl::DataLossError(absl::StrCat("model state: ", labels.size() - found, " of ",
                                              labels.size(),
                                              " labelled cells are not in the triangulation"));
    }
    Reindex(sample.attributes);
    next_id = state.next_id;
    iteration = state.iteration;
    time = state.time;
    timings = StepTimings{};
    counters = StepCounters{};
    return absl::OkStatus();
  }

  // DeformableModel::PaintBall (arguments checked there). The Delaunay triangulation of the
  // vertices kept and the ball's samples is labelled as the painted domain: the ball's label at
  // circumcentres inside the ball, elsewhere the label a cell of the old triangulation had when
  // it is one (the cells away from the ball, which keep their labels), or the old domain's label
  // at its circumcentre. Useless vertices then go, as after an iteration.
  absl::Status Paint(const SphereSeed& ball) {
    const auto t0 = Clock::now();
    const int dim = options.attribute_dim;
    const double h = sizing->EdgeLength(ball.center);
    // Old vertices this close to the ball's sphere (or inside it) give way to its samples (which
    // lie within seed_jitter·h of the sphere).
    const double reach = ball.radius + std::max(0.25, 2 * options.seed_jitter) * h;
    SphereSeed sampled = ball;
    sampled.label = 1;  // SampleSpheres samples materials' balls; the label is not read here.
    DDM_ASSIGN_OR_RETURN(
        const std::vector<Vec3> sphere,
        internal::SampleSpheres({sampled}, *sizing, options.domain, options.seed_jitter));
    const uint64_t next_id_before = next_id;
    sample.Clear();
    for (size_t i = 0; i < mesh.num_vertices(); ++i) {
      const Vec3& p = mesh.positions[i];
      if (Norm(p - ball.center) < reach) continue;
      sample.positions.push_back(p);
      sample.ids.push_back(mesh.ids[i]);
      sample.origins.push_back(static_cast<uint32_t>(i));
      for (int k = 0; k < dim; ++k) sample.attributes.push_back(attributes[i * dim + k]);
    }
    Delaunay next;
    bool swapped = false;
    try {
      // The ball's samples where they bound the new region (not inside its label already).
      CellHandle hint;
      for (const Vec3& p : sphere) {
        hint = tr.locate(ToPoint(p), hint);
        if (!tr.is_infinite(hint) && hint->info().label == ball.label) continue;
        sample.positions.push_back(p);
        sample.ids.push_back(next_id++);
        sample.origins.push_back(kNoSlot);
        for (int k = 0; k < dim; ++k) sample.attributes.push_back(0.0f);
      }
      Triangulate(sample, &next);
      // The old cells by their sorted vertex slots (one table, not a walk around a vertex per
      // new cell), with their labels.
      absl::flat_hash_map<std::array<uint32_t, 4>, int32_t> old_cells;
      old_cells.reserve(tr.number_of_finite_cells());
      for (auto c = tr.finite_cells_begin(); c != tr.finite_cells_end(); ++c) {
        std::array<uint32_t, 4> key;
        for (int i = 0; i < 4; ++i) key[i] = c->vertex(i)->info().slot;
        std::sort(key.begin(), key.end());
        old_cells.emplace(key, c->info().label);
      }
      hint = CellHandle();
      LabelCells(&next, [&](const Point& cc, CellHandle c) -> int32_t {
        if (Norm(ToVec(cc) - ball.center) < ball.radius) return ball.label;
        std::array<uint32_t, 4> key;
        bool all_old = true;
        for (int i = 0; i < 4 && all_old; ++i) {
          key[i] = c->vertex(i)->info().origin;
          all_old = key[i] != kNoSlot;
        }
        if (all_old) {
          std::sort(key.begin(), key.end());
          if (auto it = old_cells.find(key); it != old_cells.end()) return it->second;
        }
        const uint32_t near = c->vertex(0)->info().origin;
        if (hint == CellHandle() && near != kNoSlot) hint = verts[near]->cell();
        hint = tr.locate(cc, hint);
        return tr.is_infinite(hint) ? 0 : hint->info().label;
      });
      MaybeFail(internal::StepStage::kAfterLabelling);
      tr.swap(next);
      swapped = true;
      RemoveUselessVertices();
      Reindex(sample.attributes);  // Commits mesh, attributes and verts at its very end.
      next.clear();
    } catch (const std::exception& e) {
      if (swapped) tr.swap(next);
      next.clear();
      next_id = next_id_before;
      return absl::InternalError(absl::StrCat("painting the ball failed: ", e.what()));
    }
    timings = StepTimings{};
    counters = StepCounters{};
    timings.total = Seconds(t0, Clock::now());
    return absl::OkStatus();
  }

  absl::Status Step(const VelocityModel& velocity, double dt) {
    if (!std::isfinite(dt) || dt < 0) {
      return absl::InvalidArgumentError(absl::StrCat("dt must be finite and >= 0 (got ", dt, ")"));
    }
    timings = StepTimings{};
    counters = StepCounters{};
    const auto t0 = Clock::now();
    // (1) Velocity.
    DDM_RETURN_IF_ERROR(velocity.Displacements(mesh, time, dt, &displacement));
    if (displacement.size() != mesh.num_vertices()) {
      return absl::InternalError(absl::StrCat("velocity model returned ", displacement.size(),
                                              " displacements for ", mesh.num_vertices(),
                                              " vertices"));
    }
    const auto t1 = Clock::now();
    // (2) Advect; a vertex pushed out of the domain is projected back onto its boundary.
    moved_mesh.resize(mesh.num_vertices());
    moved.resize(num_frame + mesh.num_vertices());
    for (uint32_t c = 0; c < num_frame; ++c) moved[c] = frame[c];
    for (size_t i = 0; i < mesh.num_vertices(); ++i) {
      if (!IsFinite(displacement[i])) {
        return absl::InvalidArgumentError(absl::StrCat(
            "velocity model returned a non-finite displacement at vertex id ", mesh.ids[i]));
      }
      moved_mesh[i] = options.domain.Clamp(mesh.positions[i] + displacement[i]);
      moved[num_frame + i] = ToPoint(moved_mesh[i]);
    }
    const auto t2 = Clock::now();
    // (3) Resample interface edges.
    const uint64_t next_id_before = next_id;
    resampler.Run(mesh, moved_mesh, attributes, *sizing, options, &next_id, &sample, &counters);
    for (Vec3& p : sample.positions) p = options.domain.Clamp(p);  // Curved splits may bulge.
    const auto t3 = Clock::now();
    Delaunay next;
    bool swapped = false;
    try {
      // (4) Ω_{n+1}: the moved cells, without the inverted ones. The old triangulation is
      // discarded after this iteration, so its vertices simply take their moved positions.
      for (size_t i = 0; i < mesh.num_vertices(); ++i) {
        verts[num_frame + i]->set_point(moved[num_frame + i]);
      }
      // (5) The Delaunay triangulation of E_{n+1}, labelled by Ω_{n+1} at circumcentres. The
      // two share nothing (Ω reads and marks the old cells; the new points go into `next`):
      // with threads, Ω is indexed on one while the triangulation starts on the other, whose
      // insertion tasks that thread then joins.
      StepCounters omega_counters;
      double omega_seconds = 0;
      const auto t4 = Clock::now();
      const bool beside = BesideEachOther(
          [&] {
            const auto a = Clock::now();
            omega.Build(tr, options.domain, &omega_counters);
            omega_seconds = Seconds(a, Clock::now());
          },
          [&] { Triangulate(sample, &next); });
      counters.inverted_cells += omega_counters.inverted_cells;
      MaybeFail(internal::StepStage::kAfterOmega);
      MaybeFail(internal::StepStage::kAfterDelaunay);
      const auto t5 = Clock::now();
      LabelByMovedDomain(&next);
      MaybeFail(internal::StepStage::kAfterLabelling);
      const auto t6 = Clock::now();
      // (6) Remove useless vertices. The old triangulation stays in `next` (and verts, mesh
      // and attributes describe it) until the new one is complete.
      tr.swap(next);
      swapped = true;
      MaybeFail(internal::StepStage::kAfterSwap);
      RemoveUselessVertices();
      MaybeFail(internal::StepStage::kAfterCleanup);
      const auto t7 = Clock::now();
      Reindex(sample.attributes);  // Commits mesh, attributes and verts at its very end.
      next.clear();
      const auto t8 = Clock::now();
      timings.omega = omega_seconds;
      timings.delaunay = Seconds(t4, t5) - (beside ? 0.0 : omega_seconds);  // Ω beside it.
      timings.labelling = Seconds(t5, t6);
      timings.cleanup = Seconds(t6, t7);
      timings.interface = Seconds(t7, t8);
    } catch (const std::exception& e) {
      // The strong guarantee: the old triangulation back, its points where they were, the ids
      // the failed resampling took given back. The model is as before the call.
      if (swapped) tr.swap(next);
      next.clear();
      for (size_t i = 0; i < mesh.num_vertices(); ++i) {
        verts[num_frame + i]->set_point(ToPoint(mesh.positions[i]));
      }
      next_id = next_id_before;
      return absl::InternalError(absl::StrCat("iteration ", iteration + 1, ": ", e.what()));
    }
    timings.velocity = Seconds(t0, t1);
    timings.advect = Seconds(t1, t2);
    timings.resample = Seconds(t2, t3);
    timings.total = Seconds(t0, Clock::now());
    ++iteration;
    time += dt;
    return absl::OkStatus();
  }
};

DeformableModel::DeformableModel(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
DeformableModel::~DeformableModel() = default;

absl::StatusOr<std::unique_ptr<DeformableModel>> DeformableModel::FromSpheres(
    const ModelOptions& options, const std::vector<SphereSeed>& seeds, const ShouldStop& stop) {
  DDM_RETURN_IF_ERROR(ValidateOptions(options));
  for (size_t i = 0; i < seeds.size(); ++i) {
    const SphereSeed& s = seeds[i];
    if (!IsFinite(s.center)) {
      return absl::InvalidArgumentError(absl::StrCat("seeds[", i, "].center must be finite"));
    }
    if (!std::isfinite(s.radius) || s.radius <= 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("seeds[", i, "].radius must be > 0 (got ", s.radius, ")"));
    }
    if (s.label <= 0 || s.label > kMaxLabel) {
      return absl::InvalidArgumentError(absl::StrCat("seeds[", i, "].label must be in 1..",
                                                     kMaxLabel, " (got ", s.label,
                                                     "; 0 is background)"));
    }
  }
  auto impl = std::make_unique<Impl>(options);
  DDM_ASSIGN_OR_RETURN(
      const std::vector<Vec3> points,
      internal::SampleSpheres(seeds, *impl->sizing, options.domain, options.seed_jitter, stop));
  DDM_RETURN_IF_ERROR(impl->Initialize(
      points, [&seeds](const Vec3& p) { return internal::SeedLabelAt(seeds, p); }, stop));
  return std::unique_ptr<DeformableModel>(new DeformableModel(std::move(impl)));
}

absl::StatusOr<std::unique_ptr<DeformableModel>> DeformableModel::FromLabelImage(
    const ModelOptions& options, const volume::LabelImage& image, const ShouldStop& stop) {
  DDM_RETURN_IF_ERROR(ValidateOptions(options));
  DDM_RETURN_IF_ERROR(image.frame.Validate("image"));
  if (image.voxels.size() != image.frame.num_voxels()) {
    return absl::InvalidArgumentError(absl::StrCat("image.voxels has ", image.voxels.size(),
                                                   " values for ", image.frame.num_voxels(),
                                                   " voxels"));
  }
  for (const int32_t l : image.voxels) {
    if (l < 0 || l > kMaxLabel) {
      return absl::InvalidArgumentError(
          absl::StrCat("image.voxels: labels must be in 0..", kMaxLabel, " (got ", l, ")"));
    }
  }
  auto impl = std::make_unique<Impl>(options);
  DDM_ASSIGN_OR_RETURN(const std::vector<Vec3> points,
                       internal::SampleLabelBoundaries(image, *impl->sizing, options.domain, stop));
  DDM_RETURN_IF_ERROR(impl->Initialize(
      points, [&image](const Vec3& p) { return volume::NearestLabel(image, ToPoint3(p)); }, stop));
  return std::unique_ptr<DeformableModel>(new DeformableModel(std::move(impl)));
}

absl::StatusOr<std::unique_ptr<DeformableModel>> DeformableModel::FromPoints(
    const ModelOptions& options, const std::vector<Vec3>& points,
    const std::function<int32_t(const Vec3&)>& label_at) {
  DDM_RETURN_IF_ERROR(ValidateOptions(options));
  for (size_t i = 0; i < points.size(); ++i) {
    if (!IsFinite(points[i])) {
      return absl::InvalidArgumentError(absl::StrCat("points[", i, "] must be finite"));
    }
    if (!options.domain.Contains(points[i])) {
      return absl::InvalidArgumentError(absl::StrCat("points[", i, "] is outside the domain"));
    }
  }
  auto impl = std::make_unique<Impl>(options);
  DDM_RETURN_IF_ERROR(impl->Initialize(points, [&label_at](const Vec3& p) {
    const int32_t l = label_at(p);
    return l < 0 ? 0 : l;
  }));
  return std::unique_ptr<DeformableModel>(new DeformableModel(std::move(impl)));
}

absl::StatusOr<std::unique_ptr<DeformableModel>> DeformableModel::FromState(
    const ModelOptions& options, const ModelState& state) {
  DDM_RETURN_IF_ERROR(ValidateOptions(options));
  auto impl = std::make_unique<Impl>(options);
  DDM_RETURN_IF_ERROR(impl->Restore(state));
  return std::unique_ptr<DeformableModel>(new DeformableModel(std::move(impl)));
}

ModelState DeformableModel::ExportState() const {
  const Impl& im = *impl_;
  ModelState s;
  s.ids = im.mesh.ids;
  s.positions = im.mesh.positions;
  s.attributes = im.attributes;
  for (auto c = im.tr.finite_cells_begin(); c != im.tr.finite_cells_end(); ++c) {
    if (c->info().label == 0) continue;
    std::array<uint32_t, 4> cell;
    for (int i = 0; i < 4; ++i) cell[i] = c->vertex(i)->info().slot - im.num_frame;
    s.cells.push_back(cell);
    s.cell_labels.push_back(c->info().label);
  }
  s.next_id = im.next_id;
  s.iteration = im.iteration;
  s.time = im.time;
  return s;
}

absl::Status DeformableModel::Step(const VelocityModel& velocity, double dt) {
  return impl_->Step(velocity, dt);
}

const InterfaceMesh& DeformableModel::mesh() const { return impl_->mesh; }
int64_t DeformableModel::iteration() const { return impl_->iteration; }
double DeformableModel::time() const { return impl_->time; }
const ModelOptions& DeformableModel::options() const { return impl_->options; }
const std::vector<float>& DeformableModel::attributes() const { return impl_->attributes; }

std::vector<Vec3> DeformableModel::FramePoints() const {
  std::vector<Vec3> out;
  for (const Point& p : impl_->frame) out.push_back(ToVec(p));
  return out;
}

void DeformableModel::SetAttributes(const std::function<void(const Vec3&, float*)>& f) {
  const int dim = impl_->options.attribute_dim;
  for (size_t i = 0; i < impl_->mesh.num_vertices(); ++i) {
    f(impl_->mesh.positions[i], impl_->attributes.data() + i * dim);
  }
}

volume::LabelImage DeformableModel::Rasterize(const volume::ImageFrame& frame) const {
  volume::LabelImage out;
  out.frame = frame;
  out.voxels.assign(frame.num_voxels(), 0);
  const Delaunay& tr = impl_->tr;
  // The labelled cells in chunks, on the model's threads: every voxel centre lies in exactly one
  // cell (on a shared facet: the one the perturbation says), so the chunks write disjoint voxels.
  // A voxel centre on the domain's boundary (the first or last slice) is perturbed into the
  // domain (InwardPerturbation): a region the volume's box cuts (an organ through the first or
  // last slice) keeps its voxels there, on every side of the box alike.
  const Box3& domain = impl_->options.domain;
  std::vector<CellHandle> labelled;
  for (auto c = tr.finite_cells_begin(); c != tr.finite_cells_end(); ++c) {
    if (c->info().label != 0) labelled.push_back(c);
  }
  internal::ForEachChunk(
      labelled.size(), impl_->options.threads, [&](int, size_t begin, size_t end) {
        for (size_t n = begin; n < end; ++n) {
          const CellHandle c = labelled[n];
          const int32_t label = c->info().label;
          const Point* p[4];
          std::array<std::array<double, 3>, 4> q;  // The cell in continuous index space.
          for (int i = 0; i < 4; ++i) {
            p[i] = &c->vertex(i)->point();
            q[i] = frame.PhysicalToIndex({p[i]->x(), p[i]->y(), p[i]->z()});
          }
          internal::ForEachTetCandidate(q, frame.size, [&](int i, int j, int k) {
            // A grid point a rounding beyond the domain (a coarser grid's last centre) is on it.
            const volume::Point3 g = frame.IndexToPhysical(i, j, k);
            const Vec3 x = domain.Clamp(Vec3{g[0], g[1], g[2]});
            const Point xp(x.x, x.y, x.z);
            const internal::Perturbation inward = internal::InwardPerturbation(xp, domain);
            for (int f = 0; f < 4; ++f) {
              if (internal::OrientPerturbed(
                      *p[CGAL::Triangulation_utils_3::vertex_triple_index(f, 0)],
                      *p[CGAL::Triangulation_utils_3::vertex_triple_index(f, 1)],
                      *p[CGAL::Triangulation_utils_3::vertex_triple_index(f, 2)], xp,
                      inward) <= 0) {
                return;
              }
            }
            out.voxels[frame.Offset(i, j, k)] = label;
          });
        }
      });
  return out;
}

absl::Status DeformableModel::SetSizing(std::shared_ptr<const SizingField> sizing) {
  if (sizing == nullptr) {
    impl_->sizing = std::make_shared<UniformSizing>(impl_->options.edge_length);
    return absl::OkStatus();
  }
  const double h = sizing->MinEdgeLength();
  if (!std::isfinite(h) || h <= 0) {
    return absl::InvalidArgumentError("sizing: MinEdgeLength() must be > 0");
  }
  impl_->sizing = std::move(sizing);
  return absl::OkStatus();
}

const SizingField& DeformableModel::sizing() const { return *impl_->sizing; }

void DeformableModel::SetThreads(int threads) {
  impl_->options.threads = std::clamp(threads, 1, 256);
}

absl::Status DeformableModel::PaintBall(const SphereSeed& ball) {
  if (!IsFinite(ball.center)) return absl::InvalidArgumentError("ball.center must be finite");
  if (!std::isfinite(ball.radius) || !(ball.radius > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("ball.radius must be > 0 mm (got ", ball.radius, ")"));
  }
  if (ball.label < 0 || ball.label > kMaxLabel) {
    return absl::InvalidArgumentError(
        absl::StrCat("ball.label must be in 0..", kMaxLabel, " (got ", ball.label, ")"));
  }
  if (!impl_->options.domain.Contains(ball.center)) {
    return absl::InvalidArgumentError("ball.center is outside the domain");
  }
  SphereSeed clamped = ball;  // A larger ball paints the same cells (its centre is inside).
  clamped.radius = std::min(ball.radius, impl_->options.domain.Diagonal());
  return impl_->Paint(clamped);
}

int32_t DeformableModel::LabelAt(const Vec3& p) const {
  if (!IsFinite(p) || !impl_->options.domain.Contains(p)) return 0;
  const CellHandle c = impl_->tr.locate(ToPoint(p));
  return impl_->tr.is_infinite(c) ? 0 : c->info().label;
}

bool DeformableModel::IsValid() const {
  const Delaunay& tr = impl_->tr;
  const uint32_t num_frame = impl_->num_frame;
  if (!tr.is_valid() || tr.dimension() != 3) return false;
  for (auto c = tr.all_cells_begin(); c != tr.all_cells_end(); ++c) {
    const int32_t l = c->info().label;
    if (l < 0) return false;
    if (l != 0 && tr.is_infinite(c)) return false;
    for (int i = 0; i < 4 && l != 0; ++i) {
      if (c->vertex(i)->info().slot < num_frame) return false;  // Frame cells are background.
    }
  }
  std::vector<CellHandle> around;
  for (auto v = tr.finite_vertices_begin(); v != tr.finite_vertices_end(); ++v) {
    if (v->info().slot < num_frame) continue;
    around.clear();
    tr.incident_cells(v, std::back_inserter(around));
    bool two = false;
    for (const CellHandle& c : around) two |= c->info().label != around.front()->info().label;
    if (!two) return false;  // A useless vertex survived.
  }
  const InterfaceMesh& m = impl_->mesh;
  if (m.num_vertices() + num_frame != tr.number_of_vertices()) return false;
  for (const auto& t : m.triangles) {
    for (const uint32_t v : t) {
      if (v >= m.num_vertices()) return false;
    }
  }
  return true;
}

Snapshot DeformableModel::TakeSnapshot(const SnapshotParts& parts) const {
  const Impl& im = *impl_;
  const Delaunay& tr = im.tr;
  Snapshot s;
  s.iteration = im.iteration;
  s.time = im.time;
  if (parts.mesh) s.mesh = im.mesh;
  s.has_topology = parts.topology;
  s.num_vertices = static_cast<int64_t>(im.mesh.num_vertices());
  s.num_cells = static_cast<int64_t>(tr.number_of_finite_cells());
  s.num_interface_facets = static_cast<int64_t>(im.mesh.num_triangles());
  s.timings = im.timings;
  s.counters = im.counters;

  // Labels present, densely indexed: nothing below is sized by a label's value. Every labelled
  // region meets another label somewhere (the frame cells around the domain are background), so
  // the interface's facets name every label; the cells need no pass of their own.
  std::vector<int32_t> present;
  {
    std::unordered_set<int32_t> seen;
    int32_t previous = 0;
    auto note = [&](int32_t l) {
      if (l == 0 || l == previous) return;  // Neighbouring cells mostly share a label.
      previous = l;
      if (seen.insert(l).second) present.push_back(l);
    };
    for (const auto& lab : im.mesh.triangle_labels) {
      note(lab[0]);
      note(lab[1]);
    }
  }
  std::sort(present.begin(), present.end());
  const size_t num_labels = present.size();
  int32_t last_label = 0;
  size_t last_index = 0;
  // The index of label l != 0; num_labels (a sink slot, never reported) for a label that has
  // cells but no interface, which cannot happen. Consecutive lookups repeat a lot.
  auto index_of = [&](int32_t l) {
    if (l != last_label) {
      last_label = l;
      const auto it = std::lower_bound(present.begin(), present.end(), l);
      last_index =
          it != present.end() && *it == l ? static_cast<size_t>(it - present.begin()) : num_labels;
    }
    return last_index;
  };

  // Region volumes from their boundaries (divergence theorem): every labelled region is bounded
  // by interface triangles only (the frame cells around the domain are background), each
  // oriented towards its front label, so V(l) = Σ_back det/6 − Σ_front det/6 with the domain's
  // centre as origin — a pass over the triangles instead of the cells. The result does not
  // depend on how the model was built (threads, a restore: the order of the triangles), since
  // convergence tests compare volumes: each triangle's term is computed from its vertices
  // starting at the lexicographically smallest position, and the terms are summed in fixed
  // point (units of 2^-62 of R³, R the domain's half diagonal, which bounds every |det|).
  const InterfaceMesh& m = im.mesh;
  const Vec3 origin = 0.5 * (im.options.domain.lo + im.options.domain.hi);
  const double radius = 0.5 * Norm(im.options.domain.Extent());
  const double quantum = radius * radius * radius * 0x1p-62;
  std::vector<__int128> volume_units(num_labels + 1, 0);
  auto before = [](const Vec3& a, const Vec3& b) {
    return a.x != b.x ? a.x < b.x : a.y != b.y ? a.y < b.y : a.z < b.z;
  };
  for (size_t t = 0; t < m.triangles.size(); ++t) {
    const auto& tri = m.triangles[t];
    int first_vertex = 0;
    for (int i = 1; i < 3; ++i) {
      if (before(m.positions[tri[i]], m.positions[tri[first_vertex]])) first_vertex = i;
    }
    const Vec3 a = m.positions[tri[first_vertex]] - origin;
    const Vec3 b = m.positions[tri[(first_vertex + 1) % 3]] - origin;
    const Vec3 c = m.positions[tri[(first_vertex + 2) % 3]] - origin;
    const __int128 units = std::llround(Dot(a, Cross(b, c)) / (6 * quantum));
    const auto& lab = m.triangle_labels[t];
    if (lab[0] != 0) volume_units[index_of(lab[0])] -= units;
    if (lab[1] != 0) volume_units[index_of(lab[1])] += units;
  }
  // Components: union-find over the labelled cells joined through same-label facets.
  std::vector<int> components(num_labels + 1, 0);
  if (parts.topology) {
    std::vector<CellHandle> cells;
    for (auto c = tr.finite_cells_begin(); c != tr.finite_cells_end(); ++c) {
      if (c->info().label == 0) continue;
      c->info().index = static_cast<uint32_t>(cells.size());
      cells.push_back(c);
    }
    std::vector<uint32_t> parent(cells.size());
    std::iota(parent.begin(), parent.end(), 0u);
    auto find = [&parent](uint32_t x) {
      while (parent[x] != x) x = parent[x] = parent[parent[x]];
      return x;
    };
    for (const CellHandle& c : cells) {
      const int32_t l = c->info().label;
      for (int i = 0; i < 4; ++i) {
        const CellHandle n = c->neighbor(i);
        // A labelled neighbour is finite (labelled cells never touch the frame).
        if (n->info().label != l) continue;
        const uint32_t a = find(c->info().index), b = find(n->info().index);
        if (a != b) parent[std::max(a, b)] = std::min(a, b);
      }
    }
    for (const CellHandle& c : cells) {
      if (find(c->info().index) == c->info().index) ++components[index_of(c->info().label)];
    }
  }
  // Boundary surfaces: area, facets and V − E + F per label, over each label's own triangles.
  // Unique vertices and edges are counted without sorting the whole list: vertices get a
  // per-label local number (a stamp), edges (u < v) are grouped by u in a counting sort (CSR)
  // and deduplicated within each u's short list.
  const size_t nv = parts.topology ? m.num_vertices() : 0;
  std::vector<double> area(num_labels, 0.0);
  std::vector<uint32_t> first(num_labels + 1, 0);  // CSR of the triangles of each label.
  for (const auto& lab : m.triangle_labels) {
    for (const int32_t l : lab) {
      if (l != 0) ++first[index_of(l) + 1];
    }
  }
  for (size_t k = 0; k < num_labels; ++k) first[k + 1] += first[k];
  std::vector<uint32_t> tris(first[num_labels]);
  std::vector<uint32_t> at(first.begin(), first.end() - 1);
  for (size_t t = 0; t < m.triangles.size(); ++t) {
    const auto& tri = m.triangles[t];
    const double a = 0.5 * Norm(Cross(m.positions[tri[1]] - m.positions[tri[0]],
                                      m.positions[tri[2]] - m.positions[tri[0]]));
    for (const int32_t l : m.triangle_labels[t]) {
      if (l == 0) continue;
      const size_t k = index_of(l);
      area[k] += a;
      tris[at[k]++] = static_cast<uint32_t>(t);
    }
  }
  std::vector<int64_t> stamp(nv, -1);
  std::vector<uint32_t> local(nv), start, fill, next, vstart, vtris, link_parent, link_stamp;
  std::vector<uint8_t> pinched;
  for (size_t k = 0; k < num_labels; ++k) {
    const int64_t facets = first[k + 1] - first[k];
    LabelStats ls;
    ls.label = present[k];
    ls.volume = static_cast<double>(volume_units[k]) * quantum;
    ls.area = area[k];
    ls.boundary_facets = facets;
    if (!parts.topology) {
      s.labels.push_back(ls);
      continue;
    }
    uint32_t unique_vertices = 0;
    for (uint32_t i = first[k]; i < first[k + 1]; ++i) {
      for (const uint32_t v : m.triangles[tris[i]]) {
        if (stamp[v] != static_cast<int64_t>(k)) {
          stamp[v] = static_cast<int64_t>(k);
          local[v] = unique_vertices++;
        }
      }
    }
    start.assign(unique_vertices + 1, 0);
    for (uint32_t i = first[k]; i < first[k + 1]; ++i) {
      const auto& tri = m.triangles[tris[i]];
      for (int e = 0; e < 3; ++e) ++start[std::min(local[tri[e]], local[tri[(e + 1) % 3]]) + 1];
    }
    for (uint32_t v = 0; v < unique_vertices; ++v) start[v + 1] += start[v];
    next.assign(start[unique_vertices], 0);
    fill.assign(start.begin(), start.end() - 1);
    for (uint32_t i = first[k]; i < first[k + 1]; ++i) {
      const auto& tri = m.triangles[tris[i]];
      for (int e = 0; e < 3; ++e) {
        const uint32_t a = local[tri[e]], b = local[tri[(e + 1) % 3]];
        next[fill[std::min(a, b)]++] = std::max(a, b);
      }
    }
    // Edges with their multiplicity among the label's triangles: a closed manifold surface has
    // two triangles on every edge; other counts are non-manifold edges (their ends are
    // non-manifold vertices).
    int64_t unique_edges = 0, bad_edges = 0;
    pinched.assign(unique_vertices, 0);
    for (uint32_t v = 0; v < unique_vertices; ++v) {
      auto lo = next.begin() + start[v], hi = next.begin() + start[v + 1];
      std::sort(lo, hi);  // A few entries: the edges from v to higher vertices.
      for (auto run = lo; run != hi;) {
        auto end = run;
        while (end != hi && *end == *run) ++end;
        ++unique_edges;
        if (end - run != 2) {
          ++bad_edges;
          pinched[v] = pinched[*run] = 1;
        }
        run = end;
      }
    }
    // Vertices whose triangles form more than one fan (two sheets touching at a point): the
    // link of a vertex (the opposite edges of its triangles) has more than one component.
    vstart.assign(unique_vertices + 1, 0);
    for (uint32_t i = first[k]; i < first[k + 1]; ++i) {
      for (const uint32_t v : m.triangles[tris[i]]) ++vstart[local[v] + 1];
    }
    for (uint32_t v = 0; v < unique_vertices; ++v) vstart[v + 1] += vstart[v];
    vtris.assign(vstart[unique_vertices], 0);
    fill.assign(vstart.begin(), vstart.end() - 1);
    for (uint32_t i = first[k]; i < first[k + 1]; ++i) {
      for (const uint32_t v : m.triangles[tris[i]]) vtris[fill[local[v]]++] = tris[i];
    }
    link_parent.resize(unique_vertices);
    link_stamp.assign(unique_vertices, UINT32_MAX);
    auto link_root = [&](uint32_t x) {
      while (link_parent[x] != x) x = link_parent[x] = link_parent[link_parent[x]];
      return x;
    };
    for (uint32_t v = 0; v < unique_vertices; ++v) {
      if (pinched[v]) continue;
      int link_vertices = 0, unions = 0;
      for (uint32_t j = vstart[v]; j < vstart[v + 1]; ++j) {
        std::array<uint32_t, 2> ab;
        int n = 0;
        for (const uint32_t w : m.triangles[vtris[j]]) {
          if (local[w] != v) ab[n++] = local[w];
        }
        for (const uint32_t w : ab) {
          if (link_stamp[w] != v) {
            link_stamp[w] = v;
            link_parent[w] = w;
            ++link_vertices;
          }
        }
        const uint32_t ra = link_root(ab[0]), rb = link_root(ab[1]);
        if (ra != rb) {
          link_parent[ra] = rb;
          ++unions;
        }
      }
      if (link_vertices - unions > 1) pinched[v] = 1;
    }
    int64_t bad_vertices = 0;
    for (uint32_t v = 0; v < unique_vertices; ++v) bad_vertices += pinched[v];
    ls.components = components[k];
    ls.euler_characteristic = static_cast<int>(unique_vertices - unique_edges + facets);
    ls.non_manifold_edges = bad_edges;
    ls.non_manifold_vertices = bad_vertices;
    s.labels.push_back(ls);
  }
  return s;
}

}  // namespace ddm::engine
