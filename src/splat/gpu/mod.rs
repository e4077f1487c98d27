//! Gaussian splatting on the GPU (wgpu, WGSL compute): the same model as
//! [`crate::splat::reference`], in f32.
//!
//! - [`layout`]: the buffers every kernel agrees on (scene parameters, projected Gaussians,
//!   their gradients, per-pixel images, the uniform block), and conversions to and from the CPU
//!   types. Kernels are written against this module; change it and both sides together.
//! - [`sort`]: stable LSD radix sort of `u32` keys with `u32` payloads (4-bit digits, only the
//!   passes the key bits need).
//! - [`tiles`]: tile binning (depth sort, per-Gaussian tile counts, prefix sum, tile-id sort,
//!   per-tile ranges) and its CPU twin for tests.
//! - [`raster`]: the tiled rasterizer forward and backward ([`raster::RasterKernels`],
//!   [`raster::RasterFrame`]).
//! - [`error`]: the error type of these kernels, [`error::SplatGpuError`].
//!
//! - [`project`]: the per-Gaussian projection kernels, forward and backward (with the pose
//!   gradient reduced on the GPU).
//! - [`error`]: the kernels' error type, [`SplatGpuError`].
//!
//! The pipeline per frame: *project* (one thread per Gaussian: cull, EWA, SH colour, normal,
//! bounding extents) → *tiles* (stable radix sort of the Gaussians by depth, count 16×16 tiles
//! per Gaussian, prefix sum, write (tile, Gaussian) pairs in depth order, stable radix sort by
//! tile id, tile ranges) →
//! *rasterize* (one workgroup per tile, front to back). Backward runs the rasterizer back to
//! front per pixel, accumulating `ProjectedGradsGpu` ([`layout`]) per Gaussian, then projection
//! backward per Gaussian to the scene parameters and the pose.

pub mod error;
pub mod layout;
pub mod project;
pub mod raster;
pub mod renderer;
pub mod sort;
pub mod tiles;

pub use error::SplatGpuError;
