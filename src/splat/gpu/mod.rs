//! Gaussian splatting on the GPU (wgpu, WGSL compute): the same model as
//! [`crate::splat::reference`], in f32.
//!
//! - [`layout`]: the buffers every kernel agrees on (scene parameters, projected Gaussians,
//!   their gradients, per-pixel images, the uniform block), and conversions to and from the CPU
//!   types. Kernels are written against this module; change it and both sides together.
//!
//! - [`project`]: the per-Gaussian projection kernels, forward and backward (with the pose
//!   gradient reduced on the GPU).
//! - [`error`]: the kernels' error type, [`SplatGpuError`].
//!
//! The pipeline per frame: *project* (one thread per Gaussian: cull, EWA, SH colour, normal,
//! bounding extents) → *tiles* (count 16×16 tiles per Gaussian, prefix sum, write
//! (depth, Gaussian) keys, two stable 32-bit radix sorts: by depth, then by tile, tile ranges) →
//! *rasterize* (one workgroup per tile, front to back). Backward runs the rasterizer back to
//! front per pixel, accumulating [`layout::ProjectedGradsGpu`] per Gaussian, then projection
//! backward per Gaussian to the scene parameters and the pose.

pub mod error;
pub mod layout;
pub mod project;
pub mod raster;
pub mod renderer;
pub mod sort;
pub mod tiles;

pub use error::SplatGpuError;
