//! glomesh: photos to lean, clean, measured meshes.
//!
//! Rooms, lowest first (a room never imports a higher one):
//! - [`ids`]: identifier newtypes.
//! - [`camera`]: COLMAP camera models, projection, distortion.
//! - [`geometry`]: rigid and similarity transforms, Umeyama, robust estimation (MSAC).
//! - [`io`]: COLMAP database and sparse models.
//! - [`bridge`]: the `cxx` bridges to Ceres (bundle adjustment, global positioning) and CGAL
//!   (Delaunay, validity, mesh predicates), with safe wrappers.
//! - [`gpu`]: the wgpu context (adapter choice, feature probing) and compute kernels.
//! - [`sfm`]: global structure from motion.
//! - [`mesh`]: marching tetrahedra, smoothers, quality reports, export.
//! - [`train`]: the photometric loss (L1 + SSIM) and Adam, CPU references and GPU kernels.
//! - [`eval`]: pose metrics against a reference.
//! - [`train`]: joint pose–appearance training of the splats.
//! - [`surface`]: the mesh of a trained scene (pivots, Delaunay, TSDF, marching tetrahedra).
//! - [`report`]: the self-contained HTML page of a reconstruct run (below [`pipeline`], which
//!   writes it last).

pub mod bridge;
pub mod camera;
pub mod eval;
pub mod features;
pub mod geometry;
pub mod gpu;
pub mod ids;
pub mod io;
pub mod mesh;
pub mod pipeline;
pub mod report;
pub mod sfm;
pub mod splat;
pub mod surface;
pub mod train;
