//! The mesh in the loop (MILo + Meshfacto, SPEC §5): from a fraction of the run on, each step
//! extracts a mesh from the Gaussians' pivots and a learnable SDF per pivot (marching tets over
//! their Delaunay tetrahedralization), rasterizes it in the step's view, and pulls mesh and
//! splats together with L_MD and L_MN (mesh depth and normals against the splats' median depth
//! and its normals), while Meshfacto's smoothers keep the mesh regular. Gradients reach the
//! splats through the render backward (their depth) and the pivots (means, scales, rotations)
//! and the SDF through marching tets.
//!
//! - [`chain`]: the CPU half in f64 (pivots, marching tets, losses, the backward), tested
//!   against finite differences through the f64 reference rasterizer;
//! - [`term`]: the trainer term that runs it with the wgpu rasterizer ([`MeshLoop`]);
//! - [`options`]: [`MeshLoopOptions`], `[train.mesh]` in the config.

pub mod chain;
pub mod options;
pub mod term;

pub use options::MeshLoopOptions;
pub use term::{sdf_group, MeshLoop, MeshLoopStats, SDF_LOGITS};
