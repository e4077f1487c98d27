//! Buffer layouts shared by the splatting kernels (std430; every struct here has a WGSL twin
//! with the same field order and offsets, asserted in the tests below).
//!
//! # Scene parameters ([`SceneBuffers`])
//! One flat `array<f32>` per parameter, Gaussian `i` at `i·stride ..`: means 3, log-scales 3,
//! quaternions 4 (`[w, x, y, z]`, unnormalized), opacity logits 1, SH 48 (`sh[k][channel]` at
//! `i·48 + 3k + channel`, all 16 coefficients stored whatever the degree in use). Gradients use
//! the same layout, so Adam and every elementwise kernel treat each as one flat vector.
//!
//! # Projected Gaussians ([`ProjectedGpu`], 80 bytes, indexed by Gaussian, not sorted)
//! Culled Gaussians (the reference's culling rule) are all zeros; the tile pass treats
//! `opacity == 0` as culled. `extent` is [`Projected::bounding_half_extents`]: the count and
//! write passes both derive a tile rectangle from `mean2d ± extent` and keep its tiles that the
//! ellipse `m² ≤ m2_max` reaches, with shared WGSL functions, so they agree bit for bit.
//!
//! # Gradients of projected Gaussians (`ProjectedGradsGpu`, 16 f32, indexed by Gaussian)
//! Flat `array<f32>` (atomics in the rasterizer backward), offsets in [`proj_grad`]. The conic
//! is stored symmetric `(a, b, c)` = `[[a, b], [b, c]]`, so its `b` gradient is `G₀₁ + G₁₀` of
//! the reference's full-matrix gradient.
//!
//! # Images (row-major, pixel `j·width + i`)
//! `rgba: array<vec4f>` (RGB and alpha), `depth: array<vec2f>` (expected, median),
//! `normal: array<vec4f>` (xyz, w unused). Output cotangents use the same three layouts.

use bytemuck::{Pod, Zeroable};
use nalgebra::{Isometry3, Vector3};

use crate::gpu::GpuContext;
use crate::splat::camera::{Pinhole, RenderOptions};
use crate::splat::gaussians::Gaussians;
use crate::splat::reference::project::Projected;
use crate::splat::reference::{OutputGrads, RenderOutput};
use crate::splat::sh::SH_COEFFS_MAX;

/// Side of a square tile in pixels (3DGS / gsplat).
pub const TILE_SIZE: u32 = 16;
/// f32 per Gaussian in each scene buffer.
pub const MEAN_STRIDE: usize = 3;
pub const LOG_SCALE_STRIDE: usize = 3;
pub const QUAT_STRIDE: usize = 4;
pub const OPACITY_STRIDE: usize = 1;
pub const SH_STRIDE: usize = 3 * SH_COEFFS_MAX;

/// Offsets into one Gaussian's `ProjectedGradsGpu` record.
pub mod proj_grad {
    pub const MEAN2D_X: usize = 0;
    pub const MEAN2D_Y: usize = 1;
    pub const CONIC_A: usize = 2;
    pub const CONIC_B: usize = 3;
    pub const CONIC_C: usize = 4;
    pub const OPACITY: usize = 5;
    pub const COLOR: usize = 6; // 6, 7, 8
    pub const NORMAL: usize = 9; // 9, 10, 11
    pub const DEPTH: usize = 12;
    /// f32 per Gaussian (13 used, padded to 16).
    pub const STRIDE: usize = 16;
}

/// One projected Gaussian; WGSL twin:
/// ```wgsl
/// struct Projected {
///     mean2d: vec2f, depth: f32, opacity: f32,
///     conic: vec3f, _pad0: f32,
///     color: vec3f, _pad1: f32,
///     normal: vec3f, _pad2: f32,
///     extent: vec2f, m2_max: f32, _pad3: f32,
/// }
/// ```
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ProjectedGpu {
    /// Pixels, COLMAP convention.
    pub mean2d: [f32; 2],
    /// Camera-frame `z` of the mean: the sort key and the composited depth.
    pub depth: f32,
    /// After sigmoid (and the anti-aliasing compensation); 0 marks a culled Gaussian.
    pub opacity: f32,
    /// `Σ2D⁻¹` as `(a, b, c)`.
    pub conic: [f32; 3],
    pub _pad0: f32,
    pub color: [f32; 3],
    pub _pad1: f32,
    /// Camera frame, facing the camera.
    pub normal: [f32; 3],
    pub _pad2: f32,
    /// Half-widths (px) of the box outside which the Gaussian reaches no pixel.
    pub extent: [f32; 2],
    /// [`Projected::contribution_m2_max`]: pixels with `m² > m2_max` get no contribution (the
    /// tile pass's ellipse–tile test).
    pub m2_max: f32,
    pub _pad3: f32,
}

impl ProjectedGpu {
    /// The GPU record of a reference projection (`None` extents → culled, all zeros).
    pub fn from_reference(p: &Projected, options: &RenderOptions) -> Self {
        let Some(extent) = p.bounding_half_extents(options) else {
            return Self::default();
        };
        let f = |v: f64| v as f32;
        Self {
            mean2d: [f(p.mean2d.x), f(p.mean2d.y)],
            depth: f(p.mean_cam.z),
            opacity: f(p.opacity),
            conic: [f(p.conic[(0, 0)]), f(p.conic[(0, 1)]), f(p.conic[(1, 1)])],
            color: p.color.map(f),
            normal: [f(p.normal.x), f(p.normal.y), f(p.normal.z)],
            extent: [f(extent.x), f(extent.y)],
            m2_max: f(p.contribution_m2_max(options)),
            ..Self::default()
        }
    }

    /// True for a culled Gaussian.
    pub fn is_culled(&self) -> bool {
        self.opacity == 0.0
    }
}

/// The projected records of every Gaussian of a scene (culled ones zero), from the reference
/// projection: the input that rasterizer tests feed the GPU.
pub fn projected_from_reference(
    projected: &[Projected],
    num_gaussians: usize,
    options: &RenderOptions,
) -> Vec<ProjectedGpu> {
    let mut out = vec![ProjectedGpu::default(); num_gaussians];
    for p in projected {
        out[p.index] = ProjectedGpu::from_reference(p, options);
    }
    out
}

/// Camera and options for one frame, one uniform block; WGSL twin:
/// ```wgsl
/// struct RenderUniforms {
///     rotation: mat3x3f,       // cam_from_world rotation, column-major (3 × vec4 in memory)
///     translation: vec3f, near: f32,
///     focal: vec2f, principal: vec2f,
///     image_size: vec2u, tile_count: vec2u,
///     background: vec3f, eps2d: f32,
///     alpha_min: f32, alpha_max: f32, transmittance_min: f32, max_mahalanobis_sq: f32,
///     num_gaussians: u32, sh_degree: u32, antialiased: u32, _pad: u32,
/// }
/// ```
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct RenderUniforms {
    /// Columns of the rotation of `cam_from_world`, each padded to 4 (WGSL `mat3x3f`).
    pub rotation: [[f32; 4]; 3],
    pub translation: [f32; 3],
    pub near: f32,
    pub focal: [f32; 2],
    pub principal: [f32; 2],
    pub image_size: [u32; 2],
    /// Tiles per row and per column, `ceil(size / TILE_SIZE)`.
    pub tile_count: [u32; 2],
    pub background: [f32; 3],
    pub eps2d: f32,
    pub alpha_min: f32,
    pub alpha_max: f32,
    pub transmittance_min: f32,
    pub max_mahalanobis_sq: f32,
    pub num_gaussians: u32,
    /// Degree in use: `min(scene degree, options.max_sh_degree, 3)`.
    pub sh_degree: u32,
    /// 1 for the anti-aliased (Mip-Splatting compensation) mode.
    pub antialiased: u32,
    pub _pad: u32,
}

impl RenderUniforms {
    pub fn new(
        cam_from_world: &Isometry3<f64>,
        camera: &Pinhole,
        options: &RenderOptions,
        num_gaussians: usize,
        scene_sh_degree: usize,
    ) -> Self {
        let r = cam_from_world.rotation.to_rotation_matrix().into_inner();
        let t = cam_from_world.translation.vector;
        let column = |c: usize| [r[(0, c)] as f32, r[(1, c)] as f32, r[(2, c)] as f32, 0.0];
        let tiles = |n: usize| (n as u32).div_ceil(TILE_SIZE);
        Self {
            rotation: [column(0), column(1), column(2)],
            translation: [t.x as f32, t.y as f32, t.z as f32],
            near: options.near as f32,
            focal: [camera.fx as f32, camera.fy as f32],
            principal: [camera.cx as f32, camera.cy as f32],
            image_size: [camera.width as u32, camera.height as u32],
            tile_count: [tiles(camera.width), tiles(camera.height)],
            background: options.background.map(|v| v as f32),
            eps2d: options.eps2d as f32,
            alpha_min: options.alpha_min as f32,
            alpha_max: options.alpha_max as f32,
            transmittance_min: options.transmittance_min as f32,
            max_mahalanobis_sq: options.max_mahalanobis_sq as f32,
            num_gaussians: num_gaussians as u32,
            sh_degree: scene_sh_degree.min(options.max_sh_degree).min(3) as u32,
            antialiased: u32::from(options.antialiased),
            _pad: 0,
        }
    }
}

/// Scene parameters flattened to f32 in the [`SceneBuffers`] layout (CPU side).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneArrays {
    pub means: Vec<f32>,
    pub log_scales: Vec<f32>,
    pub quats: Vec<f32>,
    pub opacity_logits: Vec<f32>,
    pub sh: Vec<f32>,
}

impl SceneArrays {
    pub fn from_gaussians(g: &Gaussians) -> Self {
        let f = |v: &f64| *v as f32;
        Self {
            means: g.means.iter().flat_map(|m| m.iter().map(f)).collect(),
            log_scales: g.log_scales.iter().flat_map(|s| s.iter().map(f)).collect(),
            quats: g.quats.iter().flat_map(|q| q.iter().map(f)).collect(),
            opacity_logits: g.opacity_logits.iter().map(f).collect(),
            sh: g
                .sh
                .iter()
                .flat_map(|s| s.iter().flatten().map(f))
                .collect(),
        }
    }

    /// Back to a scene of the given SH degree (f32 values widened).
    pub fn to_gaussians(&self, sh_degree: usize) -> Gaussians {
        let n = self.opacity_logits.len();
        let mut g = Gaussians::empty(sh_degree);
        for i in 0..n {
            let v3 = |a: &[f32]| Vector3::new(a[0] as f64, a[1] as f64, a[2] as f64);
            let q = &self.quats[i * QUAT_STRIDE..][..QUAT_STRIDE];
            let mut sh = [[0.0; 3]; SH_COEFFS_MAX];
            for (k, coeff) in sh.iter_mut().enumerate() {
                for (c, v) in coeff.iter_mut().enumerate() {
                    *v = self.sh[i * SH_STRIDE + 3 * k + c] as f64;
                }
            }
            g.push(
                v3(&self.means[i * MEAN_STRIDE..]),
                v3(&self.log_scales[i * LOG_SCALE_STRIDE..]),
                [q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64],
                self.opacity_logits[i] as f64,
                sh,
            );
        }
        g
    }
}

/// The scene (or its gradients) on the GPU: one storage buffer per parameter, each at least 4
/// bytes so that an empty scene still binds.
pub struct SceneBuffers {
    pub num_gaussians: usize,
    pub means: wgpu::Buffer,
    pub log_scales: wgpu::Buffer,
    pub quats: wgpu::Buffer,
    pub opacity_logits: wgpu::Buffer,
    pub sh: wgpu::Buffer,
}

fn padded(values: &[f32]) -> Vec<f32> {
    if values.is_empty() {
        vec![0.0]
    } else {
        values.to_vec()
    }
}

impl SceneBuffers {
    /// Uploads `arrays` (usage: storage, copy source and destination).
    pub fn upload(ctx: &GpuContext, label: &str, arrays: &SceneArrays) -> Self {
        let make = |name: &str, values: &[f32]| {
            ctx.storage_buffer_from_slice(
                &format!("{label}.{name}"),
                &padded(values),
                wgpu::BufferUsages::empty(),
            )
        };
        Self {
            num_gaussians: arrays.opacity_logits.len(),
            means: make("means", &arrays.means),
            log_scales: make("log_scales", &arrays.log_scales),
            quats: make("quats", &arrays.quats),
            opacity_logits: make("opacity_logits", &arrays.opacity_logits),
            sh: make("sh", &arrays.sh),
        }
    }

    /// All-zero buffers for `num_gaussians` (gradient accumulators).
    pub fn zeroed(ctx: &GpuContext, label: &str, num_gaussians: usize) -> Self {
        let n = num_gaussians;
        let zeros = SceneArrays {
            means: vec![0.0; n * MEAN_STRIDE],
            log_scales: vec![0.0; n * LOG_SCALE_STRIDE],
            quats: vec![0.0; n * QUAT_STRIDE],
            opacity_logits: vec![0.0; n * OPACITY_STRIDE],
            sh: vec![0.0; n * SH_STRIDE],
        };
        Self::upload(ctx, label, &zeros)
    }

    /// Reads every buffer back in one sync (tests, checkpoints, PLY export).
    pub fn download(&self, ctx: &GpuContext) -> Result<SceneArrays, crate::gpu::GpuError> {
        let n = self.num_gaussians as u64;
        let encoder = ctx.encoder("glomesh scene download");
        let reads = ctx.submit_and_read::<f32>(
            encoder,
            &[
                (&self.means, n * MEAN_STRIDE as u64),
                (&self.log_scales, n * LOG_SCALE_STRIDE as u64),
                (&self.quats, n * QUAT_STRIDE as u64),
                (&self.opacity_logits, n * OPACITY_STRIDE as u64),
                (&self.sh, n * SH_STRIDE as u64),
            ],
        )?;
        let mut reads = reads.into_iter();
        let mut next = || reads.next().unwrap_or_default();
        Ok(SceneArrays {
            means: next(),
            log_scales: next(),
            quats: next(),
            opacity_logits: next(),
            sh: next(),
        })
    }
}

/// Output images in the GPU layout (CPU side), `width·height` entries each.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImagesGpu {
    pub rgba: Vec<[f32; 4]>,
    pub depth: Vec<[f32; 2]>,
    pub normal: Vec<[f32; 4]>,
}

impl ImagesGpu {
    /// Output cotangents in the GPU layout.
    pub fn from_output_grads(g: &OutputGrads) -> Self {
        let f = |v: f64| v as f32;
        Self {
            rgba: g
                .rgb
                .iter()
                .zip(&g.alpha)
                .map(|(c, a)| [f(c[0]), f(c[1]), f(c[2]), f(*a)])
                .collect(),
            depth: g
                .expected_depth
                .iter()
                .zip(&g.median_depth)
                .map(|(e, m)| [f(*e), f(*m)])
                .collect(),
            normal: g
                .normal
                .iter()
                .map(|n| [f(n[0]), f(n[1]), f(n[2]), 0.0])
                .collect(),
        }
    }

    /// Widened to the reference's output type.
    pub fn to_render_output(&self, width: usize, height: usize) -> RenderOutput {
        let d = |v: f32| v as f64;
        RenderOutput {
            width,
            height,
            rgb: self
                .rgba
                .iter()
                .map(|c| [d(c[0]), d(c[1]), d(c[2])])
                .collect(),
            alpha: self.rgba.iter().map(|c| d(c[3])).collect(),
            expected_depth: self.depth.iter().map(|v| d(v[0])).collect(),
            median_depth: self.depth.iter().map(|v| d(v[1])).collect(),
            normal: self
                .normal
                .iter()
                .map(|n| [d(n[0]), d(n[1]), d(n[2])])
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    #[test]
    fn layouts_match_their_wgsl_twins() {
        assert_eq!(size_of::<ProjectedGpu>(), 80);
        assert_eq!(offset_of!(ProjectedGpu, conic), 16);
        assert_eq!(offset_of!(ProjectedGpu, color), 32);
        assert_eq!(offset_of!(ProjectedGpu, normal), 48);
        assert_eq!(offset_of!(ProjectedGpu, extent), 64);
        assert_eq!(offset_of!(ProjectedGpu, m2_max), 72);
        assert_eq!(size_of::<RenderUniforms>(), 144);
        assert_eq!(offset_of!(RenderUniforms, translation), 48);
        assert_eq!(offset_of!(RenderUniforms, focal), 64);
        assert_eq!(offset_of!(RenderUniforms, image_size), 80);
        assert_eq!(offset_of!(RenderUniforms, background), 96);
        assert_eq!(offset_of!(RenderUniforms, alpha_min), 112);
        assert_eq!(offset_of!(RenderUniforms, num_gaussians), 128);
    }

    #[test]
    fn scene_arrays_round_trip() {
        let mut g = Gaussians::empty(3);
        let mut sh = [[0.0; 3]; SH_COEFFS_MAX];
        for (k, c) in sh.iter_mut().enumerate() {
            *c = [k as f64, 0.5 * k as f64, -(k as f64)];
        }
        g.push(
            Vector3::new(1.0, 2.0, 3.0),
            Vector3::new(-1.0, -2.0, -3.0),
            [0.5, 0.5, -0.5, 0.25],
            0.75,
            sh,
        );
        let arrays = SceneArrays::from_gaussians(&g);
        assert_eq!(arrays.sh.len(), SH_STRIDE);
        assert_eq!(arrays.sh[3 * 5 + 2], -5.0);
        assert_eq!(arrays.to_gaussians(3), g);
    }
}
