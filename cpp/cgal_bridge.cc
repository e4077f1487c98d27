#include "cgal_bridge.h"

#include <CGAL/Delaunay_triangulation_3.h>
#include <CGAL/Delaunay_triangulation_cell_base_3.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/repair_degeneracies.h>
#include <CGAL/Polygon_mesh_processing/self_intersections.h>
#include <CGAL/Polygon_mesh_processing/shape_predicates.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Triangulation_data_structure_3.h>
#include <CGAL/Triangulation_vertex_base_with_info_3.h>
#include <CGAL/property_map.h>
#include <CGAL/spatial_sort.h>
#include <CGAL/Spatial_sort_traits_adapter_3.h>
#include <CGAL/version.h>

#include <algorithm>
#include <iterator>
#include <numeric>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "glomesh/src/bridge/cgal.rs.h"

namespace glomesh {
namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = K::Point_3;
using Vb = CGAL::Triangulation_vertex_base_with_info_3<uint32_t, K>;
using Cb = CGAL::Delaunay_triangulation_cell_base_3<K>;
using Tds = CGAL::Triangulation_data_structure_3<Vb, Cb>;
using Dt = CGAL::Delaunay_triangulation_3<K, Tds>;
using Mesh = CGAL::Surface_mesh<Point>;
namespace PMP = CGAL::Polygon_mesh_processing;

std::vector<Point> to_points(rust::Slice<const double> xyz) {
  if (xyz.size() % 3 != 0) throw std::invalid_argument("point coordinates are not a multiple of 3");
  const std::size_t n = xyz.size() / 3;
  std::vector<Point> points;
  points.reserve(n);
  const double* p = xyz.data();
  for (std::size_t i = 0; i < n; ++i) points.emplace_back(p[3 * i], p[3 * i + 1], p[3 * i + 2]);
  return points;
}

void check_indices(rust::Slice<const uint32_t> indices, std::size_t num_points, const char* what) {
  for (uint32_t i : indices)
    if (i >= num_points)
      throw std::out_of_range(std::string(what) + " index " + std::to_string(i) + " >= number of points " +
                              std::to_string(num_points));
}

void check_face_thresholds(double needle_threshold, double cap_threshold_cos) {
  if (!(needle_threshold >= 1.0)) throw std::invalid_argument("needle threshold must be >= 1");
  if (!(cap_threshold_cos >= -1.0 && cap_threshold_cos <= 0.0))
    throw std::invalid_argument("cap threshold (a cosine) must lie in [-1, 0]");
}

// A Surface_mesh whose vertex i is point i and whose faces share vertices by index (3 per face,
// indices already checked). Throws when Surface_mesh refuses a face.
Mesh indexed_mesh(const std::vector<Point>& points, rust::Slice<const uint32_t> faces) {
  const std::size_t num_faces = faces.size() / 3;
  Mesh mesh;
  mesh.reserve(static_cast<Mesh::size_type>(points.size()), static_cast<Mesh::size_type>(3 * num_faces),
               static_cast<Mesh::size_type>(num_faces));
  for (const Point& p : points) mesh.add_vertex(p);
  const uint32_t* f = faces.data();
  for (std::size_t i = 0; i < num_faces; ++i) {
    const Mesh::Face_index fi = mesh.add_face(Mesh::Vertex_index(f[3 * i]), Mesh::Vertex_index(f[3 * i + 1]),
                                              Mesh::Vertex_index(f[3 * i + 2]));
    if (fi == Mesh::null_face())
      throw std::runtime_error("Surface_mesh refused face " + std::to_string(i) +
                               " (non-manifold or inconsistently oriented)");
  }
  return mesh;
}

}  // namespace

rust::String cgal_version() { return rust::String(CGAL_VERSION_STR); }

struct CgalDelaunay3::Impl {
  Dt dt;
  std::vector<std::pair<uint32_t, Dt::Vertex_handle>> duplicates;
  bool validated = false;
  bool valid = false;
};

CgalDelaunay3::CgalDelaunay3(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
CgalDelaunay3::~CgalDelaunay3() = default;
int32_t CgalDelaunay3::dimension() const { return impl_->dt.dimension(); }
std::size_t CgalDelaunay3::num_vertices() const { return impl_->dt.number_of_vertices(); }
std::size_t CgalDelaunay3::num_finite_tets() const {
  return impl_->dt.dimension() == 3 ? impl_->dt.number_of_finite_cells() : 0;
}
std::size_t CgalDelaunay3::num_hull_facets() const {
  return impl_->dt.dimension() == 3 ? impl_->dt.number_of_cells() - impl_->dt.number_of_finite_cells() : 0;
}
std::size_t CgalDelaunay3::num_duplicates() const { return impl_->duplicates.size(); }
bool CgalDelaunay3::validated() const { return impl_->validated; }
bool CgalDelaunay3::is_valid() const { return impl_->valid; }

void CgalDelaunay3::copy_tets(rust::Slice<uint32_t> out) const {
  if (out.size() != 4 * num_finite_tets()) throw std::invalid_argument("copy_tets: output size mismatch");
  if (impl_->dt.dimension() != 3) return;
  uint32_t* o = out.data();
  for (auto c : impl_->dt.finite_cell_handles()) {
    for (int k = 0; k < 4; ++k) *o++ = c->vertex(k)->info();
  }
}

void CgalDelaunay3::copy_duplicates(rust::Slice<uint32_t> out) const {
  if (out.size() != 2 * num_duplicates()) throw std::invalid_argument("copy_duplicates: output size mismatch");
  uint32_t* o = out.data();
  for (const auto& d : impl_->duplicates) {
    *o++ = d.first;
    *o++ = d.second->info();
  }
}

std::size_t CgalDelaunay3::count_off_hull_faces(rust::Slice<const uint32_t> faces) const {
  if (faces.size() % 4 != 0) throw std::invalid_argument("hull faces are not a multiple of 4");
  const Dt& dt = impl_->dt;
  if (dt.dimension() != 3) throw std::logic_error("hull test needs a 3D triangulation");
  uint32_t max_index = 0;
  for (auto v : dt.finite_vertex_handles()) max_index = std::max(max_index, v->info());
  std::vector<Dt::Vertex_handle> vertex_of(static_cast<std::size_t>(max_index) + 1);
  for (auto v : dt.finite_vertex_handles()) vertex_of[v->info()] = v;
  auto vertex = [&](uint32_t i) {
    if (i >= vertex_of.size() || vertex_of[i] == Dt::Vertex_handle())
      throw std::out_of_range("hull face index " + std::to_string(i) + " is not a triangulation vertex");
    return vertex_of[i];
  };
  // The hull's tangent cone at a is spanned by a's hull edges, all of them Delaunay edges, so a
  // plane through a supports the hull iff no Delaunay neighbour of a lies strictly beyond it.
  std::size_t off_hull = 0;
  std::vector<Dt::Vertex_handle> neighbours;
  const uint32_t* f = faces.data();
  for (std::size_t k = 0; k < faces.size() / 4; ++k) {
    const Dt::Vertex_handle a = vertex(f[4 * k]), b = vertex(f[4 * k + 1]), c = vertex(f[4 * k + 2]),
                            q = vertex(f[4 * k + 3]);
    const CGAL::Orientation inner = CGAL::orientation(a->point(), b->point(), c->point(), q->point());
    if (inner == CGAL::COPLANAR) continue;
    neighbours.clear();
    dt.finite_adjacent_vertices(a, std::back_inserter(neighbours));
    for (const auto& w : neighbours) {
      if (CGAL::orientation(a->point(), b->point(), c->point(), w->point()) == -inner) {
        ++off_hull;
        break;
      }
    }
  }
  return off_hull;
}

std::unique_ptr<CgalDelaunay3> cgal_delaunay_3(rust::Slice<const double> points_xyz, bool validate) {
  const std::vector<Point> points = to_points(points_xyz);
  if (points.size() > 0xFFFFFFFFu) throw std::length_error("more than 2^32 - 1 points");
  auto impl = std::make_unique<CgalDelaunay3::Impl>();
  Dt& dt = impl->dt;

  // What Delaunay_triangulation_3::insert(first, last) does for (point, info) ranges, spelled out:
  // spatial sort, then insert with the previous vertex as hint. Locating first lets a duplicate be
  // reported against the vertex that holds it (the library's range insert silently overwrites the
  // info with the later duplicate's); the vertex keeps the smallest input index of its group.
  std::vector<std::size_t> order(points.size());  // size_t: the key type of the pointer property map
  std::iota(order.begin(), order.end(), std::size_t{0});
  using Pmap = CGAL::Pointer_property_map<Point>::const_type;
  using SortTraits = CGAL::Spatial_sort_traits_adapter_3<K, Pmap>;
  CGAL::spatial_sort(order.begin(), order.end(), SortTraits(CGAL::make_property_map(points)));

  Dt::Vertex_handle hint;
  for (const std::size_t i : order) {
    const uint32_t idx = static_cast<uint32_t>(i);
    const Point& p = points[i];
    Dt::Locate_type lt;
    int li = 0, lj = 0;
    const Dt::Cell_handle start = hint == Dt::Vertex_handle() ? dt.infinite_cell() : hint->cell();
    const Dt::Cell_handle c = dt.locate(p, lt, li, lj, start);
    if (lt == Dt::VERTEX) {
      const Dt::Vertex_handle v = c->vertex(li);
      if (idx < v->info()) {
        impl->duplicates.emplace_back(v->info(), v);
        v->info() = idx;
      } else {
        impl->duplicates.emplace_back(idx, v);
      }
      hint = v;
      continue;
    }
    hint = dt.insert(p, lt, c, li, lj);
    hint->info() = idx;
  }
  if (validate) {
    impl->validated = true;
    impl->valid = dt.is_valid(false);
  }
  return std::make_unique<CgalDelaunay3>(std::move(impl));
}

void cgal_check_tets(rust::Slice<const double> points_xyz, rust::Slice<const uint32_t> tets,
                     rust::Slice<const uint32_t> face_pairs, rust::Slice<int8_t> orientation_out,
                     rust::Slice<uint8_t> pair_flags_out) {
  const std::vector<Point> points = to_points(points_xyz);
  if (tets.size() % 4 != 0) throw std::invalid_argument("tet indices are not a multiple of 4");
  if (face_pairs.size() % 4 != 0) throw std::invalid_argument("face pairs are not a multiple of 4");
  const std::size_t num_tets = tets.size() / 4;
  const std::size_t num_pairs = face_pairs.size() / 4;
  if (orientation_out.size() != num_tets) throw std::invalid_argument("orientation output size mismatch");
  if (pair_flags_out.size() != num_pairs) throw std::invalid_argument("pair flag output size mismatch");
  check_indices(tets, points.size(), "tet vertex");

  const uint32_t* t = tets.data();
  auto vertex = [&](std::size_t tet, std::size_t k) -> const Point& { return points[t[4 * tet + k]]; };
  for (std::size_t i = 0; i < num_tets; ++i) {
    orientation_out[i] =
        static_cast<int8_t>(CGAL::orientation(vertex(i, 0), vertex(i, 1), vertex(i, 2), vertex(i, 3)));
  }

  // Whether tet `a` (with orientation o) has point q strictly inside its circumsphere; flat tets have
  // no sphere and are reported through their orientation instead.
  auto strictly_inside = [&](std::size_t a, const Point& q) {
    const CGAL::Orientation o = static_cast<CGAL::Orientation>(orientation_out[a]);
    if (o == CGAL::COPLANAR) return false;
    const CGAL::Oriented_side s = CGAL::side_of_oriented_sphere(vertex(a, 0), vertex(a, 1), vertex(a, 2), vertex(a, 3), q);
    return o == CGAL::POSITIVE ? s == CGAL::ON_POSITIVE_SIDE : s == CGAL::ON_NEGATIVE_SIDE;
  };

  const uint32_t* fp = face_pairs.data();
  for (std::size_t k = 0; k < num_pairs; ++k) {
    const std::size_t a = fp[4 * k], b = fp[4 * k + 2];
    const uint32_t ia = fp[4 * k + 1], ib = fp[4 * k + 3];
    if (a >= num_tets || b >= num_tets || ia > 3 || ib > 3) throw std::out_of_range("face pair out of range");
    const Point& qa = vertex(a, ia);
    const Point& qb = vertex(b, ib);
    uint8_t flags = 0;
    if (strictly_inside(a, qb) || strictly_inside(b, qa)) flags |= 1;
    const Point& f0 = vertex(a, (ia + 1) % 4);
    const Point& f1 = vertex(a, (ia + 2) % 4);
    const Point& f2 = vertex(a, (ia + 3) % 4);
    const CGAL::Orientation sa = CGAL::orientation(f0, f1, f2, qa);
    const CGAL::Orientation sb = CGAL::orientation(f0, f1, f2, qb);
    if (sa != CGAL::COPLANAR && sa == sb) flags |= 2;
    pair_flags_out[k] = flags;
  }
}

void cgal_face_predicates(rust::Slice<const double> vertices_xyz, rust::Slice<const uint32_t> faces,
                          double needle_threshold, double cap_threshold_cos, rust::Slice<uint8_t> flags_out) {
  const std::vector<Point> points = to_points(vertices_xyz);
  if (faces.size() % 3 != 0) throw std::invalid_argument("face indices are not a multiple of 3");
  const std::size_t num_faces = faces.size() / 3;
  if (flags_out.size() != num_faces) throw std::invalid_argument("face flag output size mismatch");
  check_face_thresholds(needle_threshold, cap_threshold_cos);
  check_indices(faces, points.size(), "face vertex");

  // A soup: every face gets its own three vertices, so add_face cannot fail on non-manifold or
  // inconsistently oriented input, and the predicates (local to one face) see the same geometry.
  Mesh mesh;
  mesh.reserve(static_cast<Mesh::size_type>(3 * num_faces), static_cast<Mesh::size_type>(3 * num_faces),
               static_cast<Mesh::size_type>(num_faces));
  std::vector<Mesh::Face_index> handles;
  handles.reserve(num_faces);
  const uint32_t* f = faces.data();
  for (std::size_t i = 0; i < num_faces; ++i) {
    const Mesh::Vertex_index v0 = mesh.add_vertex(points[f[3 * i]]);
    const Mesh::Vertex_index v1 = mesh.add_vertex(points[f[3 * i + 1]]);
    const Mesh::Vertex_index v2 = mesh.add_vertex(points[f[3 * i + 2]]);
    const Mesh::Face_index fi = mesh.add_face(v0, v1, v2);
    if (fi == Mesh::null_face()) throw std::runtime_error("Surface_mesh refused a soup face");
    handles.push_back(fi);
  }
  const auto null_h = boost::graph_traits<Mesh>::null_halfedge();
  for (std::size_t i = 0; i < num_faces; ++i) {
    const Mesh::Face_index fi = handles[i];
    uint8_t flags = 0;
    if (PMP::is_degenerate_triangle_face(fi, mesh)) flags |= 1;
    if (PMP::is_needle_triangle_face(fi, mesh, needle_threshold) != null_h) flags |= 2;
    if (PMP::is_cap_triangle_face(fi, mesh, cap_threshold_cos) != null_h) flags |= 4;
    flags_out[i] = flags;
  }
}

rust::Vec<uint32_t> cgal_self_intersections(rust::Slice<const double> vertices_xyz,
                                            rust::Slice<const uint32_t> faces) {
  const std::vector<Point> points = to_points(vertices_xyz);
  if (faces.size() % 3 != 0) throw std::invalid_argument("face indices are not a multiple of 3");
  check_indices(faces, points.size(), "face vertex");
  Mesh mesh = indexed_mesh(points, faces);
  std::vector<std::pair<Mesh::Face_index, Mesh::Face_index>> pairs;
  PMP::self_intersections(mesh, std::back_inserter(pairs));
  rust::Vec<uint32_t> out;
  out.reserve(2 * pairs.size());
  for (const auto& pr : pairs) {
    out.push_back(static_cast<uint32_t>(pr.first));
    out.push_back(static_cast<uint32_t>(pr.second));
  }
  return out;
}

DegenerateRepairFfi cgal_remove_almost_degenerate_faces(rust::Slice<const double> vertices_xyz,
                                                        rust::Slice<const uint32_t> faces,
                                                        rust::Slice<const uint32_t> locked_vertices,
                                                        double needle_threshold, double cap_threshold_cos) {
  const std::vector<Point> points = to_points(vertices_xyz);
  if (faces.size() % 3 != 0) throw std::invalid_argument("face indices are not a multiple of 3");
  check_face_thresholds(needle_threshold, cap_threshold_cos);
  check_indices(faces, points.size(), "face vertex");
  check_indices(locked_vertices, points.size(), "locked vertex");
  Mesh mesh = indexed_mesh(points, faces);
  // Vertices no face uses stay isolated; remove them first so that the output names only used ones.
  for (Mesh::Vertex_index v : mesh.vertices())
    if (mesh.is_isolated(v)) mesh.remove_vertex(v);

  // A locked vertex is never removed, and an edge between two locked vertices is never flipped.
  auto vertex_locked = mesh.add_property_map<Mesh::Vertex_index, bool>("v:locked", false).first;
  auto edge_locked = mesh.add_property_map<Mesh::Edge_index, bool>("e:locked", false).first;
  for (uint32_t v : locked_vertices) vertex_locked[Mesh::Vertex_index(v)] = true;
  for (Mesh::Edge_index e : mesh.edges())
    if (vertex_locked[mesh.vertex(e, 0)] && vertex_locked[mesh.vertex(e, 1)]) edge_locked[e] = true;

  DegenerateRepairFfi out;
  out.converged = PMP::experimental::remove_almost_degenerate_faces(
      mesh, cap_threshold_cos, needle_threshold, /*collapse_length_threshold=*/0.0,
      CGAL::parameters::vertex_is_constrained_map(vertex_locked).edge_is_constrained_map(edge_locked));
  // Removed elements are only marked; the index map skips them. Vertex indices are input indices.
  std::vector<uint32_t> compact(mesh.number_of_vertices() + mesh.number_of_removed_vertices(), UINT32_MAX);
  for (Mesh::Vertex_index v : mesh.vertices()) {
    compact[static_cast<std::size_t>(v)] = static_cast<uint32_t>(out.vertex_origin.size());
    out.vertex_origin.push_back(static_cast<uint32_t>(v));
  }
  out.faces.reserve(3 * mesh.number_of_faces());
  for (Mesh::Face_index fi : mesh.faces())
    for (Mesh::Vertex_index v : CGAL::vertices_around_face(mesh.halfedge(fi), mesh))
      out.faces.push_back(compact[static_cast<std::size_t>(v)]);
  return out;
}

}  // namespace glomesh
