//! 3D Delaunay tetrahedralization behind one trait, with two backends: CGAL's
//! `Delaunay_triangulation_3` through the bridge, and our own Rust Bowyer–Watson
//! ([`rust`]). Both use the same symbolic perturbation, so they return the same
//! tets (as vertex sets), also for degenerate (co-spherical, grid) inputs.

// Our backend lives in its own file but is a child of this module (one `pub mod` in mesh/mod.rs).
#[path = "delaunay_rust/mod.rs"]
pub mod rust;

use super::MeshError;
pub use crate::bridge::cgal::DuplicatePoint;
use crate::bridge::cgal::{delaunay_3_with, Delaunay3Options};
pub use rust::{delaunay_rust, delaunay_rust_with_stats, RustDelaunayOptions, RustDelaunayStats};

/// The finite tets of the Delaunay tetrahedralization of a point set.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Tetrahedralization {
    /// Input indices of each finite tet, positively oriented: (p1−p0)·((p2−p0)×(p3−p0)) > 0.
    /// Only kept indices appear, never a [`DuplicatePoint::index`].
    pub tets: Vec<[u32; 4]>,
    /// Points exactly equal to another, each mapped to the smallest equal index; sorted by index.
    pub duplicates: Vec<DuplicatePoint>,
}

/// Something that computes the Delaunay tetrahedralization of a point set.
pub trait Tetrahedralizer {
    /// Finite Delaunay tets of `points`. Errors ([`MeshError::Input`]): a non-finite coordinate,
    /// more points than `u32` indices allow, fewer than 4 distinct points or all coplanar.
    fn tetrahedralize(&self, points: &[[f64; 3]]) -> Result<Tetrahedralization, MeshError>;
}

/// CGAL 5.5 `Delaunay_triangulation_3` (EPICK, spatially sorted insertion), without its
/// `is_valid()` pass.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CgalBackend;

impl Tetrahedralizer for CgalBackend {
    fn tetrahedralize(&self, points: &[[f64; 3]]) -> Result<Tetrahedralization, MeshError> {
        rust::check_points(points)?;
        let dt = delaunay_3_with(points, &Delaunay3Options { validate: false })
            .map_err(|e| MeshError::Input(e.to_string()))?;
        Ok(Tetrahedralization {
            tets: dt.finite_tets,
            duplicates: dt.duplicates,
        })
    }
}

/// Our Rust incremental Delaunay ([`rust`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RustBackend {
    /// Insertion-order options (they change the running time, not the result).
    pub options: RustDelaunayOptions,
}

impl Tetrahedralizer for RustBackend {
    fn tetrahedralize(&self, points: &[[f64; 3]]) -> Result<Tetrahedralization, MeshError> {
        delaunay_rust(points, &self.options)
    }
}

/// Which backend [`tetrahedralize`] and [`DelaunayBackend::tetrahedralize`] use.
///
/// Default [`DelaunayBackend::Rust`]: it returns CGAL's tets (tests/delaunay.rs: random, grid,
/// co-spherical, lattice-with-copies, duplicate and kitten inputs) and is the faster of the two as
/// measured by `cargo test --bench delaunay` (uniform random points, fastest CPU time of 3
/// alternating runs, shared 2-core machine; CGAL's C++ at -O2 throughout):
///
/// | build of this crate | 100k ours / CGAL (s) | 1M ours / CGAL (s) |
/// |---------------------|----------------------|--------------------|
/// | dev, opt-level 1    | 0.41 / 0.47 (0.87×)  | 4.47 / 4.92 (0.91×) |
/// | opt-level 3 (`--config 'profile.dev.package.glomesh.opt-level=3'`) | 0.30 / 0.45 (0.67×) | 3.88 / 5.46 (0.71×) |
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DelaunayBackend {
    /// [`CgalBackend`].
    Cgal,
    /// [`RustBackend`] with default options.
    #[default]
    Rust,
}

impl Tetrahedralizer for DelaunayBackend {
    fn tetrahedralize(&self, points: &[[f64; 3]]) -> Result<Tetrahedralization, MeshError> {
        match self {
            Self::Cgal => CgalBackend.tetrahedralize(points),
            Self::Rust => RustBackend::default().tetrahedralize(points),
        }
    }
}

/// Delaunay tetrahedralization with the default backend.
pub fn tetrahedralize(points: &[[f64; 3]]) -> Result<Tetrahedralization, MeshError> {
    DelaunayBackend::default().tetrahedralize(points)
}
