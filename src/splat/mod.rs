//! Gaussian splatting on the CPU: the scene, 3DGS PLY files, and an f64 reference renderer.
//!
//! - [`camera`]: the pinhole camera and render options every renderer takes.
//! - [`gaussians`]: the scene ([`Gaussians`]): means, log-scales, quaternions, opacity logits, SH.
//! - [`init`]: the initial scene from SfM points (3DGS nearest-neighbour scales).
//! - [`sh`]: real spherical harmonics up to degree 3 (the 3DGS/gsplat basis and sign convention).
//! - [`ply`]: the INRIA 3DGS PLY layout (also written by gsplat and brush).
//! - [`reference`](mod@reference): a plain-loop f64 renderer with analytic gradients, the ground truth that the
//!   GPU kernels are tested against.

pub mod camera;
pub mod gaussians;
pub mod gpu;
pub mod images;
pub mod init;
pub mod ply;
pub mod reference;
pub mod render_views;
pub mod sh;

pub use gaussians::Gaussians;
