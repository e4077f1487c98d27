//! The wgpu context and compute kernels.
