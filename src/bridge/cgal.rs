//! CGAL 5.5 bridge: 3D Delaunay triangulation (EPICK), exact checks of a tetrahedralization built
//! elsewhere, and the Polygon Mesh Processing face predicates (degenerate, needle, cap).
//!
//! Points cross as flat `f64` slices and results come back through Rust-allocated slices, so one
//! call costs a handful of FFI crossings whatever its size. Bad input (non-finite coordinates,
//! out-of-range indices, bad thresholds) is rejected here before any C++ runs; whatever the C++ side
//! throws becomes a [`BridgeError`].

use super::BridgeError;

#[cxx::bridge(namespace = "glomesh")]
mod ffi {
    /// What `cgal_remove_almost_degenerate_faces` leaves: the input index of each kept vertex,
    /// three output indices per face, and whether CGAL treated every bad face it could.
    struct DegenerateRepairFfi {
        vertex_origin: Vec<u32>,
        faces: Vec<u32>,
        converged: bool,
    }

    unsafe extern "C++" {
        include!("cgal_bridge.h");

        type CgalDelaunay3;

        fn cgal_version() -> String;

        fn cgal_delaunay_3(points_xyz: &[f64], validate: bool) -> Result<UniquePtr<CgalDelaunay3>>;
        fn dimension(self: &CgalDelaunay3) -> i32;
        fn num_vertices(self: &CgalDelaunay3) -> usize;
        fn num_finite_tets(self: &CgalDelaunay3) -> usize;
        fn num_hull_facets(self: &CgalDelaunay3) -> usize;
        fn num_duplicates(self: &CgalDelaunay3) -> usize;
        fn validated(self: &CgalDelaunay3) -> bool;
        fn is_valid(self: &CgalDelaunay3) -> bool;
        fn copy_tets(self: &CgalDelaunay3, out: &mut [u32]) -> Result<()>;
        fn copy_duplicates(self: &CgalDelaunay3, out: &mut [u32]) -> Result<()>;
        fn count_off_hull_faces(self: &CgalDelaunay3, faces: &[u32]) -> Result<usize>;

        fn cgal_check_tets(
            points_xyz: &[f64],
            tets: &[u32],
            face_pairs: &[u32],
            orientation_out: &mut [i8],
            pair_flags_out: &mut [u8],
        ) -> Result<()>;

        fn cgal_face_predicates(
            vertices_xyz: &[f64],
            faces: &[u32],
            needle_threshold: f64,
            cap_threshold_cos: f64,
            flags_out: &mut [u8],
        ) -> Result<()>;

        fn cgal_self_intersections(vertices_xyz: &[f64], faces: &[u32]) -> Result<Vec<u32>>;

        fn cgal_remove_almost_degenerate_faces(
            vertices_xyz: &[f64],
            faces: &[u32],
            locked_vertices: &[u32],
            needle_threshold: f64,
            cap_threshold_cos: f64,
        ) -> Result<DegenerateRepairFfi>;
    }
}

const CONTEXT_DELAUNAY: &str = "CGAL Delaunay triangulation";
const CONTEXT_CHECK: &str = "CGAL tetrahedralization check";
const CONTEXT_FACES: &str = "CGAL face predicates";
const CONTEXT_SELF_INTERSECTIONS: &str = "CGAL self-intersections";
const CONTEXT_REPAIR: &str = "CGAL almost-degenerate face removal";

fn error(context: &'static str, message: impl Into<String>) -> BridgeError {
    BridgeError {
        context,
        message: message.into(),
    }
}

fn from_cxx(context: &'static str) -> impl Fn(cxx::Exception) -> BridgeError {
    move |e| error(context, e.what())
}

/// The CGAL version the bridge was compiled against (`CGAL_VERSION_STR`, e.g. "5.5.1").
pub fn cgal_version() -> String {
    ffi::cgal_version()
}

/// Rejects inputs the C++ side cannot index with `u32` or whose coordinates are not finite (CGAL's
/// predicates are undefined on NaN and would loop or crash).
fn check_points(context: &'static str, what: &str, points: &[[f64; 3]]) -> Result<(), BridgeError> {
    if u32::try_from(points.len()).is_err() {
        return Err(error(
            context,
            format!(
                "{} {what}s: more than u32::MAX cannot be indexed",
                points.len()
            ),
        ));
    }
    if let Some((i, p)) = points
        .iter()
        .enumerate()
        .find(|(_, p)| !p.iter().all(|c| c.is_finite()))
    {
        return Err(error(
            context,
            format!("{what} {i} has a non-finite coordinate {p:?}"),
        ));
    }
    Ok(())
}

fn check_indices<const N: usize>(
    context: &'static str,
    what: &str,
    cells: &[[u32; N]],
    num_points: usize,
) -> Result<(), BridgeError> {
    if let Some((i, c)) = cells
        .iter()
        .enumerate()
        .find(|(_, c)| c.iter().any(|&v| v as usize >= num_points))
    {
        return Err(error(
            context,
            format!("{what} {i} {c:?} refers past the last of {num_points} points"),
        ));
    }
    Ok(())
}

/// Options for [`delaunay_3_with`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Delaunay3Options {
    /// Run CGAL's `Delaunay_triangulation_3::is_valid()` on the result (combinatorial validity and
    /// the local empty-sphere test of every cell, exact predicates). Default true: correctness
    /// first. It costs about twice the triangulation itself (benches/cgal_delaunay.rs: 100k random
    /// points 0.51 s CPU to triangulate, +0.98 s to validate), so hot loops turn it off.
    pub validate: bool,
}

impl Default for Delaunay3Options {
    fn default() -> Self {
        Self { validate: true }
    }
}

/// An input point equal (exactly, coordinate by coordinate) to an earlier-kept one: CGAL keeps one
/// vertex per distinct point, the one with the smallest input index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct DuplicatePoint {
    /// Input index of the point that got no vertex of its own.
    pub index: u32,
    /// Input index of the vertex that stands for it (the smallest index among the equal points).
    pub kept: u32,
}

/// The finite cells of CGAL's 3D Delaunay triangulation of a point set.
#[derive(Debug, Clone, PartialEq)]
pub struct Delaunay3 {
    /// Input indices of each finite tetrahedron, positively oriented (`CGAL::orientation` of the
    /// four points in this order is POSITIVE, i.e. (p1−p0)·((p2−p0)×(p3−p0)) > 0). Only kept
    /// indices appear, never a [`DuplicatePoint::index`].
    pub finite_tets: Vec<[u32; 4]>,
    /// Number of distinct points (triangulation vertices).
    pub num_vertices: usize,
    /// Number of convex-hull facets (CGAL's infinite cells).
    pub num_hull_facets: usize,
    /// Points that were exact copies of another, sorted by `index`.
    pub duplicates: Vec<DuplicatePoint>,
    /// `is_valid()` of the triangulation, `None` when [`Delaunay3Options::validate`] was off.
    pub is_valid: Option<bool>,
    /// Affine dimension of the point set; always 3 here (lower dimensions are an error).
    pub dimension: i32,
}

/// [`delaunay_3_with`] with default options (validated).
pub fn delaunay_3(points: &[[f64; 3]]) -> Result<Delaunay3, BridgeError> {
    delaunay_3_with(points, &Delaunay3Options::default())
}

/// Delaunay tetrahedralization of `points` by CGAL (`Delaunay_triangulation_3`, EPICK kernel,
/// vertex info = input index, spatially sorted insertion).
///
/// Errors: non-finite coordinates, more than `u32::MAX` points, or a point set of affine dimension
/// below 3 (fewer than 4 distinct points, or all coplanar/collinear), with the dimension stated.
pub fn delaunay_3_with(
    points: &[[f64; 3]],
    options: &Delaunay3Options,
) -> Result<Delaunay3, BridgeError> {
    let dt = triangulate(points, options.validate)?;
    extract(points.len(), &dt)
}

/// Runs CGAL and rejects results of dimension below 3; the triangulation stays on the C++ side.
fn triangulate(
    points: &[[f64; 3]],
    validate: bool,
) -> Result<cxx::UniquePtr<ffi::CgalDelaunay3>, BridgeError> {
    check_points(CONTEXT_DELAUNAY, "point", points)?;
    let dt = ffi::cgal_delaunay_3(points.as_flattened(), validate)
        .map_err(from_cxx(CONTEXT_DELAUNAY))?;
    let d = dt
        .as_ref()
        .ok_or_else(|| error(CONTEXT_DELAUNAY, "C++ returned no triangulation"))?;
    let dimension = d.dimension();
    if dimension < 3 {
        let shape = match dimension {
            -1 => "no points",
            0 => "a single distinct point",
            1 => "collinear points",
            _ => "coplanar points",
        };
        return Err(error(
            CONTEXT_DELAUNAY,
            format!(
                "{} input points ({} distinct) span only dimension {dimension} ({shape}); a 3D \
                 triangulation needs 4 points not in one plane",
                points.len(),
                d.num_vertices()
            ),
        ));
    }
    Ok(dt)
}

fn extract(
    num_points: usize,
    dt: &cxx::UniquePtr<ffi::CgalDelaunay3>,
) -> Result<Delaunay3, BridgeError> {
    let dt = dt
        .as_ref()
        .ok_or_else(|| error(CONTEXT_DELAUNAY, "C++ returned no triangulation"))?;
    let mut finite_tets = vec![[0u32; 4]; dt.num_finite_tets()];
    dt.copy_tets(finite_tets.as_flattened_mut())
        .map_err(from_cxx(CONTEXT_DELAUNAY))?;
    let mut pairs = vec![[0u32; 2]; dt.num_duplicates()];
    dt.copy_duplicates(pairs.as_flattened_mut())
        .map_err(from_cxx(CONTEXT_DELAUNAY))?;
    let mut duplicates: Vec<DuplicatePoint> = pairs
        .into_iter()
        .map(|[index, kept]| DuplicatePoint { index, kept })
        .collect();
    duplicates.sort_unstable();
    debug_assert_eq!(dt.num_vertices() + duplicates.len(), num_points);
    Ok(Delaunay3 {
        finite_tets,
        num_vertices: dt.num_vertices(),
        num_hull_facets: dt.num_hull_facets(),
        duplicates,
        is_valid: dt.validated().then(|| dt.is_valid()),
        dimension: dt.dimension(),
    })
}

/// What [`check_tetrahedralization`] found. Counts are exact (CGAL's filtered exact predicates).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TetCheck {
    /// Number of tets checked.
    pub num_tets: usize,
    /// Tets whose orientation (`CGAL::orientation` in the given vertex order) is not POSITIVE:
    /// inverted or flat.
    pub non_positive_tets: usize,
    /// Faces shared by exactly two tets.
    pub interior_faces: usize,
    /// Faces used by one tet only (the boundary; for a triangulation of the convex hull, the
    /// hull facets).
    pub boundary_faces: usize,
    /// Faces shared by more than two tets.
    pub non_manifold_faces: usize,
    /// Interior faces where one tet's opposite vertex lies strictly inside the other tet's
    /// circumsphere (`side_of_oriented_sphere`, sign taken with the tet's orientation; flat tets
    /// have no sphere and are not tested): the local Delaunay condition fails.
    pub non_delaunay_faces: usize,
    /// Interior faces whose two opposite vertices lie strictly on the same side of the face: the
    /// two tets overlap.
    pub folded_faces: usize,
    /// Number of finite tets in CGAL's Delaunay triangulation of the same points; `None` when the
    /// points span less than 3 dimensions.
    pub cgal_num_tets: Option<usize>,
    /// Number of convex-hull facets by CGAL; `None` as above.
    pub cgal_num_hull_facets: Option<usize>,
    /// Whether the set of tets (as unordered vertex sets, duplicates mapped to their kept index)
    /// equals CGAL's. For points in general position the Delaunay triangulation is unique, so this
    /// is the strongest check; with co-spherical points other valid answers exist.
    pub same_tets_as_cgal: bool,
    /// Distinct points that no tet uses (a Delaunay triangulation uses them all); `None` as above.
    pub unreferenced_vertices: Option<usize>,
    /// Boundary faces that do not lie on the convex hull (some point lies strictly beyond their
    /// plane, exact test against CGAL's triangulation): a hole or a missing region. Boundary faces
    /// of flat tets are not tested. `None` as above.
    pub off_hull_boundary_faces: Option<usize>,
}

impl TetCheck {
    /// Whether the number of tets equals CGAL's.
    pub fn same_count_as_cgal(&self) -> bool {
        self.cgal_num_tets == Some(self.num_tets)
    }

    /// Sum of the local problems: non-positive tets, non-manifold, non-Delaunay and folded faces.
    pub fn num_local_problems(&self) -> usize {
        self.non_positive_tets
            + self.non_manifold_faces
            + self.non_delaunay_faces
            + self.folded_faces
    }

    /// No local problem, every distinct point used, every boundary face on the convex hull.
    /// Together these say the tets form a locally Delaunay, hence Delaunay, triangulation of the
    /// hull, also for degenerate (co-spherical) inputs where a valid tet set may differ from
    /// CGAL's; [`Self::same_tets_as_cgal`] is the stricter check for points in general position.
    pub fn is_delaunay(&self) -> bool {
        self.num_local_problems() == 0
            && self.unreferenced_vertices == Some(0)
            && self.off_hull_boundary_faces == Some(0)
    }
}

/// One face occurrence: the face's sorted vertex indices, the tet, and the tet-local index of the
/// vertex opposite the face.
struct FaceUse {
    key: [u32; 3],
    tet: u32,
    opposite: u32,
}

/// Checks a tetrahedralization of `points` built elsewhere against exact predicates and against
/// CGAL's own Delaunay triangulation of the same points (see [`TetCheck`]). Face adjacency is
/// built here; the predicates run in C++ in one batch.
///
/// Errors: non-finite coordinates, a tet index past the last point, more than `u32::MAX` tets.
pub fn check_tetrahedralization(
    points: &[[f64; 3]],
    tets: &[[u32; 4]],
) -> Result<TetCheck, BridgeError> {
    check_points(CONTEXT_CHECK, "point", points)?;
    check_indices(CONTEXT_CHECK, "tet", tets, points.len())?;
    if u32::try_from(tets.len()).is_err() {
        return Err(error(CONTEXT_CHECK, "more than u32::MAX tets"));
    }

    let mut uses: Vec<FaceUse> = Vec::with_capacity(4 * tets.len());
    for (t, tet) in tets.iter().enumerate() {
        for opposite in 0..4u32 {
            let mut key = [0u32; 3];
            for (k, slot) in key.iter_mut().enumerate() {
                *slot = tet[(opposite as usize + 1 + k) % 4];
            }
            key.sort_unstable();
            uses.push(FaceUse {
                key,
                tet: t as u32,
                opposite,
            });
        }
    }
    uses.sort_unstable_by_key(|u| u.key);

    let (mut interior_faces, mut boundary_faces, mut non_manifold_faces) = (0, 0, 0);
    let mut face_pairs: Vec<[u32; 4]> = Vec::with_capacity(2 * tets.len());
    // Boundary faces as (a, b, c, inner vertex), in input indices.
    let mut boundary: Vec<[u32; 4]> = Vec::new();
    for group in uses.chunk_by(|a, b| a.key == b.key) {
        match group {
            [u] => {
                boundary_faces += 1;
                let inner = tets[u.tet as usize][u.opposite as usize];
                boundary.push([u.key[0], u.key[1], u.key[2], inner]);
            }
            [a, b] => {
                interior_faces += 1;
                face_pairs.push([a.tet, a.opposite, b.tet, b.opposite]);
            }
            _ => non_manifold_faces += 1,
        }
    }
    drop(uses);

    let mut orientation = vec![0i8; tets.len()];
    let mut pair_flags = vec![0u8; face_pairs.len()];
    ffi::cgal_check_tets(
        points.as_flattened(),
        tets.as_flattened(),
        face_pairs.as_flattened(),
        &mut orientation,
        &mut pair_flags,
    )
    .map_err(from_cxx(CONTEXT_CHECK))?;
    let non_positive_tets = orientation.iter().filter(|&&o| o <= 0).count();
    let non_delaunay_faces = pair_flags.iter().filter(|&&f| f & 1 != 0).count();
    let folded_faces = pair_flags.iter().filter(|&&f| f & 2 != 0).count();

    let reference = triangulate(points, false).ok();
    let mut cgal_num_tets = None;
    let mut cgal_num_hull_facets = None;
    let mut same_tets_as_cgal = false;
    let mut unreferenced_vertices = None;
    let mut off_hull_boundary_faces = None;
    if let Some(handle) = &reference {
        let dt = extract(points.len(), handle)?;
        // Map every point to the index of its vertex, so a tet naming a duplicate compares equal
        // to CGAL's tet naming the kept copy.
        let mut vertex_of: Vec<u32> = (0..points.len() as u32).collect();
        for d in &dt.duplicates {
            vertex_of[d.index as usize] = d.kept;
        }
        let canonical = |tets: &[[u32; 4]]| {
            let mut out: Vec<[u32; 4]> = tets
                .iter()
                .map(|t| {
                    let mut c = t.map(|v| vertex_of[v as usize]);
                    c.sort_unstable();
                    c
                })
                .collect();
            out.sort_unstable();
            out
        };
        same_tets_as_cgal = canonical(tets) == canonical(&dt.finite_tets);
        let mut used = vec![false; points.len()];
        for t in tets {
            for &v in t {
                used[vertex_of[v as usize] as usize] = true;
            }
        }
        let used_vertices = used.iter().filter(|&&u| u).count();
        unreferenced_vertices = Some(dt.num_vertices.saturating_sub(used_vertices));
        let boundary_kept: Vec<[u32; 4]> = boundary
            .iter()
            .map(|f| f.map(|v| vertex_of[v as usize]))
            .collect();
        if let Some(d) = handle.as_ref() {
            off_hull_boundary_faces = Some(
                d.count_off_hull_faces(boundary_kept.as_flattened())
                    .map_err(from_cxx(CONTEXT_CHECK))?,
            );
        }
        cgal_num_tets = Some(dt.finite_tets.len());
        cgal_num_hull_facets = Some(dt.num_hull_facets);
    }

    Ok(TetCheck {
        num_tets: tets.len(),
        non_positive_tets,
        interior_faces,
        boundary_faces,
        non_manifold_faces,
        non_delaunay_faces,
        folded_faces,
        cgal_num_tets,
        cgal_num_hull_facets,
        same_tets_as_cgal,
        unreferenced_vertices,
        off_hull_boundary_faces,
    })
}

/// Needle threshold of SPEC §6: longest / shortest edge ≥ 10.
pub const DEFAULT_NEEDLE_THRESHOLD: f64 = 10.0;
/// Cap threshold of SPEC §6 as CGAL takes it: cos(160°), a largest angle ≥ 160° makes a cap.
pub const DEFAULT_CAP_THRESHOLD_COS: f64 = -0.939_692_620_785_908_4;

/// CGAL's classes of one triangle (`CGAL::Polygon_mesh_processing` 5.5 predicates).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FaceClasses {
    /// `is_degenerate_triangle_face`: the three points are collinear (exact), zero area.
    pub degenerate: bool,
    /// `is_needle_triangle_face`: longest / shortest edge ≥ the threshold, or an edge of length 0.
    pub needle: bool,
    /// `is_cap_triangle_face`: an angle whose cosine is ≤ the threshold (an angle ≥ its arccos);
    /// never for a face with a zero-length edge.
    pub cap: bool,
}

/// CGAL's degenerate / needle / cap classification of each face of a triangle mesh.
///
/// `needle_threshold` bounds longest / shortest edge (≥ 1; SPEC default
/// [`DEFAULT_NEEDLE_THRESHOLD`]); `cap_threshold_cos` is the cosine of the smallest angle that
/// makes a cap, in [−1, 0] (e.g. cos 160° = [`DEFAULT_CAP_THRESHOLD_COS`]). The mesh is built as a
/// soup in C++, so any index triples work (non-manifold, inconsistently oriented, repeated indices).
///
/// Errors: non-finite coordinates, indices past the last vertex, thresholds out of range.
pub fn face_predicates(
    vertices: &[[f64; 3]],
    faces: &[[u32; 3]],
    needle_threshold: f64,
    cap_threshold_cos: f64,
) -> Result<Vec<FaceClasses>, BridgeError> {
    check_points(CONTEXT_FACES, "vertex", vertices)?;
    check_indices(CONTEXT_FACES, "face", faces, vertices.len())?;
    check_face_thresholds(CONTEXT_FACES, needle_threshold, cap_threshold_cos)?;
    // Surface_mesh indexes with u32 and the soup has 3 vertices per face.
    if faces.len() > (u32::MAX / 3) as usize {
        return Err(error(
            CONTEXT_FACES,
            format!("{} faces: too many for a soup", faces.len()),
        ));
    }
    let mut flags = vec![0u8; faces.len()];
    ffi::cgal_face_predicates(
        vertices.as_flattened(),
        faces.as_flattened(),
        needle_threshold,
        cap_threshold_cos,
        &mut flags,
    )
    .map_err(from_cxx(CONTEXT_FACES))?;
    Ok(flags
        .into_iter()
        .map(|f| FaceClasses {
            degenerate: f & 1 != 0,
            needle: f & 2 != 0,
            cap: f & 4 != 0,
        })
        .collect())
}

/// The needle and cap thresholds of [`face_predicates`] and [`remove_almost_degenerate_faces`].
fn check_face_thresholds(
    context: &'static str,
    needle_threshold: f64,
    cap_threshold_cos: f64,
) -> Result<(), BridgeError> {
    if !(needle_threshold >= 1.0 && needle_threshold.is_finite()) {
        return Err(error(
            context,
            format!("needle threshold {needle_threshold} must be a finite ratio >= 1"),
        ));
    }
    if !(-1.0..=0.0).contains(&cap_threshold_cos) {
        return Err(error(
            context,
            format!(
                "cap threshold {cap_threshold_cos} must be a cosine in [-1, 0] (an angle of 90° to 180°)"
            ),
        ));
    }
    Ok(())
}

/// Self-intersecting face pairs by CGAL's `PMP::self_intersections` (faces sharing vertex
/// indices are adjacent, as in [`crate::mesh::self_intersect`]); each pair smaller index first,
/// sorted. The cross-check of `mesh::self_intersect`.
///
/// Errors: non-finite coordinates, indices past the last vertex, a face Surface_mesh refuses
/// (non-manifold or inconsistently oriented connectivity).
pub fn self_intersections(
    vertices: &[[f64; 3]],
    faces: &[[u32; 3]],
) -> Result<Vec<[u32; 2]>, BridgeError> {
    check_points(CONTEXT_SELF_INTERSECTIONS, "vertex", vertices)?;
    check_indices(CONTEXT_SELF_INTERSECTIONS, "face", faces, vertices.len())?;
    let flat = ffi::cgal_self_intersections(vertices.as_flattened(), faces.as_flattened())
        .map_err(from_cxx(CONTEXT_SELF_INTERSECTIONS))?;
    let mut pairs: Vec<[u32; 2]> = flat
        .chunks_exact(2)
        .map(|p| [p[0].min(p[1]), p[0].max(p[1])])
        .collect();
    pairs.sort_unstable();
    pairs.dedup();
    Ok(pairs)
}

/// What [`remove_almost_degenerate_faces`] returns.
#[derive(Clone, Debug, PartialEq)]
pub struct DegenerateRepair {
    /// For each output vertex, the input vertex it is (vertices never move).
    pub vertex_origin: Vec<u32>,
    /// The faces, indexing the output vertices.
    pub faces: Vec<[u32; 3]>,
    /// False when CGAL stopped with bad faces it could neither collapse nor flip.
    pub converged: bool,
}

/// Removes needles and caps (thresholds as in [`face_predicates`]) by CGAL's
/// `PMP::experimental::remove_almost_degenerate_faces`: a needle's shortest edge collapses onto
/// one of its ends (the one that changes the enclosed volume least, when the collapse keeps the
/// mesh manifold and turns no face over), a cap's longest edge is flipped (when that makes it
/// better). No vertex moves, so attributes follow through [`DegenerateRepair::vertex_origin`].
/// `locked` vertices are never removed, and edges between two of them never flipped.
///
/// Errors: non-finite coordinates, indices past the last vertex, thresholds out of range, a face
/// Surface_mesh refuses (non-manifold or inconsistently oriented connectivity).
pub fn remove_almost_degenerate_faces(
    vertices: &[[f64; 3]],
    faces: &[[u32; 3]],
    locked: &[u32],
    needle_threshold: f64,
    cap_threshold_cos: f64,
) -> Result<DegenerateRepair, BridgeError> {
    check_points(CONTEXT_REPAIR, "vertex", vertices)?;
    check_indices(CONTEXT_REPAIR, "face", faces, vertices.len())?;
    check_face_thresholds(CONTEXT_REPAIR, needle_threshold, cap_threshold_cos)?;
    if let Some(v) = locked.iter().find(|&&v| v as usize >= vertices.len()) {
        return Err(error(
            CONTEXT_REPAIR,
            format!(
                "locked vertex {v} refers past the last of {} vertices",
                vertices.len()
            ),
        ));
    }
    // In a child process: CGAL 5.5 crashes on some meshes here ([`super::isolated`]).
    let bytes = super::isolated::in_child(|| {
        let out = ffi::cgal_remove_almost_degenerate_faces(
            vertices.as_flattened(),
            faces.as_flattened(),
            locked,
            needle_threshold,
            cap_threshold_cos,
        );
        match out {
            Ok(out) => {
                let mut bytes = vec![0, u8::from(out.converged)];
                super::isolated::put_u32s(&mut bytes, &out.vertex_origin);
                super::isolated::put_u32s(&mut bytes, &out.faces);
                bytes
            }
            Err(e) => [&[1u8][..], e.what().as_bytes()].concat(),
        }
    })
    .map_err(|e| error(CONTEXT_REPAIR, format!("CGAL {e}")))?;
    match bytes.split_first() {
        Some((0, rest)) => {
            let mut at = 1;
            let vertex_origin = super::isolated::take_u32s(rest, &mut at);
            let flat = super::isolated::take_u32s(rest, &mut at);
            let (Some(vertex_origin), Some(flat)) = (vertex_origin, flat) else {
                return Err(error(CONTEXT_REPAIR, "the child's result was cut short"));
            };
            Ok(DegenerateRepair {
                vertex_origin,
                faces: flat.chunks_exact(3).map(|f| [f[0], f[1], f[2]]).collect(),
                converged: rest.first() == Some(&1),
            })
        }
        Some((_, message)) => Err(error(CONTEXT_REPAIR, String::from_utf8_lossy(message))),
        None => Err(error(CONTEXT_REPAIR, "the child returned nothing")),
    }
}
