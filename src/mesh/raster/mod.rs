//! The differentiable mesh rasterizer of the mesh-in-the-loop phase (SPEC §5, MILo's
//! `dr.rasterize` + face-normal gather): per pixel the visible triangle, its view depth and its
//! face normal, and the vertex-position gradient of per-pixel depth and normal cotangents.
//!
//! - [`reference`]: the f64 CPU rasterizer and its backward — the ground truth.
//! - [`gpu`]: the same in WGSL compute (shaders/mesh_raster*.wgsl), f32, outputs kept in GPU
//!   buffers laid out like the splat renderer's depth/normal images.
//! - [`losses`]: MILo's mesh depth and mesh normal losses (L_MD, L_MN) with every cotangent,
//!   and the normals from a depth map's finite differences, as f64 references.
//!
//! # The per-pixel rule (both implementations)
//! - Camera: pinhole [`Pinhole`] with `cam_from_world` (`x_cam = R·x_world + t`, x right,
//!   y down, z forward); pixel `(i, j)` is sampled at its centre `(i + 0.5, j + 0.5)` (COLMAP),
//!   along the camera-frame ray `r = ((u − cx)/fx, (v − cy)/fy, 1)`, so a point `s·r` has view
//!   depth `z = s`.
//! - A triangle `(p0, p1, p2)` (camera frame) is hit where the ray's line passes through it:
//!   the edge functions `a0 = r·(p1 × (p2 − p1))`, `a1 = r·(p2 × (p0 − p2))`,
//!   `a2 = r·(p0 × (p1 − p0))` (the triple products `det[r, p_{k+1}, p_{k+2}]`, written with
//!   edge vectors for f32 conditioning) all `≥ 0` with a positive sum, or all `≤ 0` with a
//!   negative sum. Both windings are drawn (no back-face culling, as MILo's nvdiffrast call).
//! - Depth: `z = (n·p0)/(n·r)` with `n = (p1 − p0) × (p2 − p0)`: the ray–plane intersection,
//!   which equals the perspective-correct interpolation of the vertices' view z with the
//!   barycentrics `b_k = a_k / Σa`. The hit counts only when `near < z < far`: this is exact
//!   per-pixel near/far clipping (a triangle crossing the near plane shows its part beyond it,
//!   a triangle behind the camera nothing).
//! - Visibility: the smallest `z`; equal depths go to the smaller triangle index.
//! - Normal: the unit face normal `n/|n|` in the **camera frame**, in the triangle's winding
//!   (not flipped toward the camera; MILo's loss uses `|N_M·N|`). The splat renderer's normals
//!   are camera-frame too, so the two compare without a rotation.
//! - Pixels without a hit: triangle [`NO_TRIANGLE`], depth 0, normal 0.
//!
//! # Gradients
//! With visibility held fixed (the triangle id per pixel is piecewise constant and gets no
//! gradient) and **no antialiasing**: silhouettes and occlusion boundaries give no gradient,
//! unlike nvdiffrast's `dr.antialias`. The depth and normal of a pixel depend only on its
//! triangle's three vertices:
//! `∂z/∂p_k = b_k·n/(n·r)` (moving a vertex moves the plane by `b_k` times that at the hit
//! point), `∂N/∂n = (I − N Nᵀ)/|n|`, `n = e1 × e2`; world-frame gradients are `Rᵀ` times
//! camera-frame ones. Gradients with respect to the pose and the intrinsics are not computed.

pub mod gpu;
pub mod losses;
pub mod reference;
pub mod shapes;

pub use crate::splat::reference::Pinhole;
pub use losses::{
    depth_loss, depth_normals, depth_normals_vjp, normal_loss, DepthLoss, MeshLossOptions,
    NormalLoss,
};
pub use reference::{rasterize, rasterize_backward, RasterOutput};

/// The triangle id of a pixel that no triangle covers.
pub const NO_TRIANGLE: u32 = u32::MAX;

/// Options of the mesh rasterizer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshRasterOptions {
    /// Near plane, camera-frame depth in scene units: hits at `z ≤ near` are dropped. The splat
    /// renderer's default (gsplat `near_plane` 0.01), so both see the same depth range.
    pub near: f64,
    /// Far plane, scene units: hits at `z ≥ far` are dropped. Default `∞` (MILo's mesh pass has
    /// no far cut that matters; the GPU clamps it to `f32::MAX`).
    pub far: f64,
}

impl Default for MeshRasterOptions {
    fn default() -> Self {
        Self {
            near: 0.01,
            far: f64::INFINITY,
        }
    }
}

/// Why a rasterizer call was refused.
#[derive(Debug, thiserror::Error)]
pub enum MeshRasterError {
    /// Device, shader or readback failure.
    #[error(transparent)]
    Gpu(#[from] crate::gpu::GpuError),
    /// A face names a vertex that does not exist.
    #[error("face {face} names vertex {vertex}, the mesh has {vertices} vertices")]
    FaceIndex {
        face: usize,
        vertex: u32,
        vertices: usize,
    },
    /// A per-pixel triangle id (a forward output) names no face of the mesh.
    #[error("pixel {pixel} names triangle {triangle}, the mesh has {faces} faces")]
    TriangleId {
        pixel: usize,
        triangle: u32,
        faces: usize,
    },
    /// A vertex position is NaN or infinite.
    #[error("vertex {vertex} has a non-finite coordinate {position:?}")]
    NonFiniteVertex { vertex: usize, position: [f64; 3] },
    /// Bad camera or options (the message names the value).
    #[error("{0}")]
    Camera(String),
    /// Per-pixel or per-vertex inputs of the wrong length.
    #[error("{what} has {got} entries, expected {expected}")]
    Shape {
        what: &'static str,
        got: usize,
        expected: usize,
    },
    /// A size beyond what the GPU kernels index.
    #[error("{what}: {got} exceeds the limit of {limit}")]
    TooLarge {
        what: &'static str,
        got: u64,
        limit: u64,
    },
    /// A kernel variant the adapter cannot run.
    #[error("{what} needs {feature}, which the adapter {adapter:?} lacks")]
    Unavailable {
        what: &'static str,
        feature: &'static str,
        adapter: String,
    },
    /// The backward was called before a forward with the same frame.
    #[error("the backward needs a forward of the same frame first")]
    NoForward,
}

/// Checks what both rasterizers rely on: finite vertices, face indices in range, a usable
/// camera and `0 < near < far`.
pub fn check_inputs(
    positions_world: &[[f64; 3]],
    faces: &[[u32; 3]],
    camera: &Pinhole,
    options: &MeshRasterOptions,
) -> Result<(), MeshRasterError> {
    check_mesh(positions_world, faces)?;
    check_camera(camera, options)
}

/// Finite vertices, face indices in range.
pub fn check_mesh(positions_world: &[[f64; 3]], faces: &[[u32; 3]]) -> Result<(), MeshRasterError> {
    if let Some(vertex) = positions_world
        .iter()
        .position(|p| p.iter().any(|c| !c.is_finite()))
    {
        return Err(MeshRasterError::NonFiniteVertex {
            vertex,
            position: positions_world[vertex],
        });
    }
    for (face, f) in faces.iter().enumerate() {
        if let Some(&vertex) = f.iter().find(|&&v| v as usize >= positions_world.len()) {
            return Err(MeshRasterError::FaceIndex {
                face,
                vertex,
                vertices: positions_world.len(),
            });
        }
    }
    Ok(())
}

/// Finite intrinsics with focal > 0, `0 < near < far`, near finite.
pub fn check_camera(camera: &Pinhole, options: &MeshRasterOptions) -> Result<(), MeshRasterError> {
    let finite = [camera.fx, camera.fy, camera.cx, camera.cy]
        .iter()
        .all(|v| v.is_finite());
    if !finite || camera.fx <= 0.0 || camera.fy <= 0.0 {
        return Err(MeshRasterError::Camera(format!(
            "camera intrinsics fx {} fy {} cx {} cy {}: need finite values and focal > 0",
            camera.fx, camera.fy, camera.cx, camera.cy
        )));
    }
    if !(options.near > 0.0 && options.near.is_finite() && options.far > options.near) {
        return Err(MeshRasterError::Camera(format!(
            "near {} / far {}: need 0 < near < far, near finite",
            options.near, options.far
        )));
    }
    Ok(())
}
