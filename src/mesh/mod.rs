//! Meshes: pivots, marching tetrahedra, smoothers, quality reports, reading and export.
//!
//! One job per file:
//! - [`trimesh`]: the triangle-mesh type and its adjacency (edges, boundary and non-manifold
//!   edges, connected components).
//! - [`pivots`]: the 9 pivots of a Gaussian (SPEC §5) and their vector–Jacobian product.
//! - [`marching_tets`](mod@marching_tets): differentiable marching tetrahedra over pivots with an SDF.
//! - [`grid`]: a jittered Freudenthal/Kuhn tetrahedralization of a grid, for tests and benchmarks
//!   until the CGAL Delaunay is plugged in.
//! - [`fill_holes`](mod@fill_holes): closing small boundary loops with `spade`'s constrained
//!   Delaunay triangulation in their best-fit plane.
//! - [`smoothers`]: Meshfacto's smoothing losses with their gradients in the vertices.
//! - [`raster`]: the differentiable mesh rasterizer (f64 reference, GPU kernels) and MILo's
//!   mesh depth/normal losses.
//! - [`repair`]: needles and caps out of a final mesh (CGAL's almost-degenerate face removal).
//! - [`quality`]: the quality report of SPEC §6; [`face_class`]: its exact per-face classes;
//!   [`self_intersect`]: its count of self-intersecting face pairs.
//! - [`quality_cgal`]: the face-by-face cross-check of those classes against CGAL.
//! - [`report`]: the document `glomesh quality` prints (text, JSON), [`report_html`] as
//!   an HTML page with a software-rasterized picture; [`tet_file`]: `.tet` files.
//! - [`read`] / [`export`]: OBJ, PLY, OFF, glTF in; OBJ and glb out.
//! - [`spatial`]: closest points, distances and ray casts on `parry3d`'s BVH, with their f64
//!   brute-force reference.

pub mod delaunay;
pub mod export;
pub mod face_class;
pub mod fill_holes;
pub mod grid;
pub mod marching_tets;
pub mod pivots;
pub mod quality;
pub mod quality_cgal;
pub mod raster;
pub mod read;
pub mod repair;
pub mod report;
pub mod report_html;
pub mod self_intersect;
pub mod simplify;
pub mod smoothers;
pub mod spatial;
pub mod tet_file;
pub mod trimesh;

use std::path::PathBuf;

pub use export::{write_glb, write_mesh, write_obj, write_ply_mesh};
pub use fill_holes::{fill_holes, FillStats};
pub use marching_tets::{
    marching_tets, marching_tets_vjp, MarchingTetsOptions, MarchingTetsOutput,
};
pub use pivots::{gaussian_pivots, gaussian_pivots_vjp, PivotGrads};
pub use quality::{quality_report, tet_mean_ratio, tet_quality, QualityOptions, QualityReport};
pub use read::read_mesh;
pub use self_intersect::{self_intersections, SelfIntersections};
pub use trimesh::TriMesh;

/// Errors of the mesh module: reading, validating and writing meshes.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file is not a valid mesh of its format (header, truncation, syntax).
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    /// The file parsed but its content is not a usable triangle mesh.
    #[error("{path}: invalid mesh: {message}")]
    Invalid { path: PathBuf, message: String },
    /// The file extension names no format this module reads or writes.
    #[error("{path}: unsupported mesh format (expected .obj, .ply, .off, .gltf or .glb)")]
    UnsupportedFormat { path: PathBuf },
    /// Inputs to a geometric routine disagree (lengths, indices).
    #[error("invalid input: {0}")]
    Input(String),
}
