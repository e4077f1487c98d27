#pragma once
// Thin C++ layer over CGAL 5.5 for src/bridge/cgal.rs. Only geometry kernels live here (Delaunay,
// exact predicates, PMP face predicates); every decision about what to do with the answers is Rust's.
// Inputs arrive as flat slices (x, y, z per point; 4 or 3 indices per cell or face); outputs go into
// Rust-allocated slices, so a million-point call crosses the boundary a handful of times.
#include "rust/cxx.h"
#include <cstddef>
#include <cstdint>
#include <memory>

namespace glomesh {

struct DegenerateRepairFfi;

rust::String cgal_version();

// A finished 3D Delaunay triangulation (EPICK, vertex info = input index). Opaque to Rust.
class CgalDelaunay3 {
 public:
  struct Impl;
  explicit CgalDelaunay3(std::unique_ptr<Impl> impl);
  ~CgalDelaunay3();
  int32_t dimension() const;
  std::size_t num_vertices() const;
  std::size_t num_finite_tets() const;
  std::size_t num_hull_facets() const;  // infinite cells in dimension 3
  std::size_t num_duplicates() const;
  bool validated() const;
  bool is_valid() const;
  // 4 input indices per finite cell, in CGAL's (positive) vertex order; out.size() == 4 * num_finite_tets().
  void copy_tets(rust::Slice<uint32_t> out) const;
  // (duplicate index, kept index) pairs; out.size() == 2 * num_duplicates().
  void copy_duplicates(rust::Slice<uint32_t> out) const;
  // faces: 4 kept input indices per face (a, b, c, q), q the inner vertex of the tet that owns the
  // face. Counts faces whose plane has a triangulation neighbour of a strictly on the side opposite
  // q, i.e. faces that are not on the convex hull; faces with q in their plane are not counted.
  std::size_t count_off_hull_faces(rust::Slice<const uint32_t> faces) const;

 private:
  std::unique_ptr<Impl> impl_;
};

std::unique_ptr<CgalDelaunay3> cgal_delaunay_3(rust::Slice<const double> points_xyz, bool validate);

// Exact predicates over a tetrahedralization given from outside.
// orientation_out[t] = sign of CGAL::orientation of tet t (-1, 0, 1).
// face_pairs: 4 values per interior face (tet a, local index in a of the vertex opposite the face,
// tet b, same in b). pair_flags_out[k]: bit 0 = one tet's opposite vertex lies strictly inside the
// other's circumsphere; bit 1 = both opposite vertices lie strictly on the same side of the face.
void cgal_check_tets(rust::Slice<const double> points_xyz, rust::Slice<const uint32_t> tets,
                     rust::Slice<const uint32_t> face_pairs, rust::Slice<int8_t> orientation_out,
                     rust::Slice<uint8_t> pair_flags_out);

// PMP predicates per face of a triangle soup; flags_out[f]: bit 0 degenerate, bit 1 needle, bit 2 cap.
void cgal_face_predicates(rust::Slice<const double> vertices_xyz, rust::Slice<const uint32_t> faces,
                          double needle_threshold, double cap_threshold_cos,
                          rust::Slice<uint8_t> flags_out);

// Self-intersecting face pairs by CGAL's PMP::self_intersections on a Surface_mesh with the given
// connectivity (faces sharing vertex indices are adjacent); 2 face indices per pair, in no order.
// Throws when Surface_mesh refuses a face (non-manifold or inconsistently oriented input).
rust::Vec<uint32_t> cgal_self_intersections(rust::Slice<const double> vertices_xyz,
                                            rust::Slice<const uint32_t> faces);

// CGAL's PMP::experimental::remove_almost_degenerate_faces on a Surface_mesh built from an oriented
// manifold triangle mesh: needles (longest/shortest edge >= needle_threshold) lose their shortest
// edge by collapse onto one of its ends, caps (cos of the largest angle <= cap_threshold_cos) have
// the edge opposite that angle flipped. Vertices never move, so every output vertex names the input
// vertex it is (vertex_origin). Locked vertices are never removed and edges between two of them
// never flipped. Throws when Surface_mesh refuses a face (non-manifold input).
DegenerateRepairFfi cgal_remove_almost_degenerate_faces(rust::Slice<const double> vertices_xyz,
                                                        rust::Slice<const uint32_t> faces,
                                                        rust::Slice<const uint32_t> locked_vertices,
                                                        double needle_threshold, double cap_threshold_cos);

}  // namespace glomesh
