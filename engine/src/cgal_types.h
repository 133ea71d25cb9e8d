// CGAL typedefs of the engine (internal: never included by public headers).
// A 3D Delaunay triangulation on Epick whose vertices carry ids and slots and cells labels;
// with DDM_HAVE_TBB (TBB) one that several threads can build.
#ifndef DDM_ENGINE_SRC_CGAL_TYPES_H_
#define DDM_ENGINE_SRC_CGAL_TYPES_H_

#include <CGAL/Delaunay_triangulation_3.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Triangulation_cell_base_with_info_3.h>
#include <CGAL/Triangulation_vertex_base_with_info_3.h>
#ifdef DDM_HAVE_TBB
#include <CGAL/Spatial_lock_grid_3.h>
#endif

#include <cstdint>
#include <limits>

#include "ddm/engine/geometry.h"

namespace ddm::engine::internal {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = Kernel::Point_3;

inline constexpr uint32_t kNoSlot = std::numeric_limits<uint32_t>::max();

struct VertexInfo {
  uint64_t id = 0;            // Stable id (frame points: ids 0..7, never exposed).
  uint32_t slot = kNoSlot;    // Index into the model's per-vertex arrays.
  uint32_t origin = kNoSlot;  // Slot, in the previous triangulation, of the vertex it came from.
};

struct CellInfo {
  int32_t label = 0;   // Material; 0 is background.
  int32_t moved = 1;   // Sign of the orientation after the vertices moved (scratch).
  uint32_t index = 0;  // Dense index of finite cells (scratch).
};

using Vb = CGAL::Triangulation_vertex_base_with_info_3<VertexInfo, Kernel>;
using Cb =
    CGAL::Triangulation_cell_base_with_info_3<CellInfo, Kernel,
                                              CGAL::Delaunay_triangulation_cell_base_3<Kernel>>;
#ifdef DDM_HAVE_TBB
// With TBB (DDM_USE_TBB): a triangulation that threads may build together (CGAL's concurrent
// containers and a grid of spatial locks, set only while Triangulate() inserts in parallel);
// every other operation runs on one thread as with the sequential type.
inline constexpr bool kParallelDelaunay = true;
using Tds = CGAL::Triangulation_data_structure_3<Vb, Cb, CGAL::Parallel_tag>;
using LockGrid = CGAL::Spatial_lock_grid_3<CGAL::Tag_priority_blocking>;
using Delaunay = CGAL::Delaunay_triangulation_3<Kernel, Tds, CGAL::Default, LockGrid>;
#else
inline constexpr bool kParallelDelaunay = false;
using Tds = CGAL::Triangulation_data_structure_3<Vb, Cb>;
using Delaunay = CGAL::Delaunay_triangulation_3<Kernel, Tds>;
#endif
using VertexHandle = Delaunay::Vertex_handle;
using CellHandle = Delaunay::Cell_handle;

inline Point ToPoint(const Vec3& v) { return Point(v.x, v.y, v.z); }
inline Vec3 ToVec(const Point& p) { return {p.x(), p.y(), p.z()}; }

}  // namespace ddm::engine::internal

#endif  // DDM_ENGINE_SRC_CGAL_TYPES_H_
