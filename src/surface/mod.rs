//! The surface of a trained scene (`glomesh mesh`), MILo's extraction (SPEC §5) without the
//! in-training SDF refinement (yet): the 9 pivots of each Gaussian (3D-filtered scales, the
//! subset correction when a pivot budget keeps only part of the scene), their Delaunay
//! tetrahedralization, an SDF per pivot by TSDF fusion of the splats' median-depth renders
//! ([`tsdf`]), marching tetrahedra with the edge filter (a face is dropped where a crossing edge
//! is longer than the sum of its pivots' Gaussians' largest 3σ extents), vertex colours from
//! the Gaussians' base colour, optionally small components removed, then simplification
//! ([`crate::mesh::simplify`]), small holes closed ([`crate::mesh::fill_holes`]) and needles and
//! caps removed ([`crate::mesh::repair`]).
//!
//! [`extract_surface`] works on any [`FrameRenderer`] (the GPU renderer in the CLI, the f64
//! reference in tests), so every step below it is plain CPU code.

pub mod pivot_sdf;
pub mod run_dir;
pub mod tsdf;

use std::time::Instant;

use nalgebra::{Isometry3, Point3, Vector3};
use serde::Serialize;

use crate::mesh::delaunay::{DelaunayBackend, Tetrahedralizer};
use crate::mesh::pivots::{gaussian_pivots, subset_log_scale_offset, PIVOTS_PER_GAUSSIAN};
use crate::mesh::{marching_tets, MarchingTetsOptions, MeshError, TriMesh};
use crate::splat::camera::{Pinhole, RenderOptions};
use crate::splat::render_views::FrameRenderer;
use crate::splat::sh::SH_C0;
use crate::splat::Gaussians;
use tsdf::{fuse_tsdf, DepthView, TsdfStats};

/// Options of [`extract_surface`].
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SurfaceOptions {
    /// Most pivots (9 per Gaussian); above it the Gaussians of highest opacity are kept. MILo's
    /// `verylowres` is 270k (its `lowres` 540k); lavapipe-sized.
    pub max_pivots: usize,
    /// TSDF truncation as a fraction of the camera radius (the largest distance of a camera
    /// centre from their mean). SPEC §5 (MILo) says 2e-3, for an SDF it then learns; fused
    /// alone, a truncation below the pivot spacing puts every crossing at an edge's midpoint.
    /// Measured on spot-render (GT poses, 2,000 steps, 41.6k Gaussians; `glomesh eval-mesh`):
    /// 0.002 / 0.01 / 0.05 / 0.1 / 0.2 give a Chamfer distance of 1.93 / 1.67 / 0.82 / 0.62 /
    /// 1.13% of the GT bounding-box diagonal; 0.1.
    pub truncation: f64,
    /// A pixel whose splat opacity is below this shows background: the points on its ray are
    /// free (0.5: where the median depth is defined by the T ≤ 0.5 rule).
    pub min_alpha: f64,
    /// Mip-Splatting's 3D filter: a Gaussian's scale is widened by `filter_3d × z / f` of the
    /// nearest camera that sees it (its sampling interval), s̃² = s² + that² (0.2).
    pub filter_3d: f64,
    /// Drop faces whose crossing edges are longer than their pivots' extents (MILo/GOF).
    pub edge_filter: bool,
    /// Remove connected components with fewer faces than this (0: keep everything). *Chosen*:
    /// 500. The TSDF meshes stray Gaussians far from the object as small closed blobs, and one of
    /// them a scene diagonal away moves the mean distances (accuracy, Chamfer) more than the
    /// whole surface: on spot-mini at 2,000 steps, Chamfer 19.6% → 0.51% (one run), 0.99% →
    /// 0.62% (another), the F-score barely moving.
    pub min_component_faces: usize,
    /// Close boundary loops of at most this many edges ([`crate::mesh::fill_holes`]: each
    /// loop triangulated in its best-fit plane by spade's constrained Delaunay; 0: none).
    /// *Chosen*: 32. The edge filter leaves small holes in closed surfaces, and where they fall
    /// varies with thread-order float sums: over 12 spot-mini runs (GT poses, 2,000 steps) the
    /// meshes had 0–37 boundary edges in loops of 3–24 edges; a scene's open rim is far longer.
    pub fill_holes: usize,
    /// Simplify the mesh by edge collapse within this fraction of its largest piece's extent
    /// ([`crate::mesh::simplify`]; 0: off). *Chosen*: 1e-3. Measured (`glomesh mesh
    /// --min-component-faces 500`, fused SDF, with the needle and cap removal after it), 0 /
    /// 3e-4 / 1e-3: spot-render (48 GT-pose views, 2,000 steps) 95,832 / 61,862 / 30,178 faces,
    /// Chamfer 0.646 / 0.645 / 0.647% of the GT diagonal, F-score 0.791 / 0.792 / 0.791, mesh-NVS
    /// 17.40 / 17.42 / 17.46 dB; spot-mini 128,590 / 93,688 / 50,690 faces, Chamfer 0.677 /
    /// 0.677 / 0.677%. Closed and free of self-intersections throughout.
    pub simplify_error: f64,
    /// Remove needles and caps last ([`crate::mesh::repair`], at the quality report's
    /// thresholds; no vertex moves). *Chosen*: on. Measured on spot-render as above, without
    /// simplification: needles and caps 12.4% → 1.3% of the faces, Chamfer 0.644 → 0.646%.
    pub remove_needles_and_caps: bool,
    /// Delaunay of the pivots: ours (default) or CGAL's, the reference.
    #[serde(skip)]
    pub delaunay: DelaunayBackend,
}

impl Default for SurfaceOptions {
    fn default() -> Self {
        Self {
            max_pivots: 270_000,
            truncation: 0.1,
            min_alpha: 0.5,
            filter_3d: 0.2,
            edge_filter: true,
            min_component_faces: 500,
            fill_holes: 32,
            simplify_error: 1e-3,
            remove_needles_and_caps: true,
            delaunay: DelaunayBackend::default(),
        }
    }
}

/// One view to fuse: a pose and a pinhole camera at the resolution to render.
#[derive(Clone, Debug)]
pub struct SurfaceView {
    pub name: String,
    pub cam_from_world: Isometry3<f64>,
    pub camera: Pinhole,
}

/// What an extraction did, with its timings.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SurfaceStats {
    pub gaussians: usize,
    pub gaussians_used: usize,
    pub pivots: usize,
    pub tets: usize,
    pub views: usize,
    pub tsdf_observed: usize,
    pub tsdf_hidden: usize,
    pub tsdf_unseen: usize,
    pub faces_filtered: usize,
    /// Faces out of marching tets (after the edge filter), before any clean-up.
    pub faces_marching_tets: usize,
    pub faces_in_small_components: usize,
    /// What simplification did (faces before and after, the repairs).
    pub simplify: crate::mesh::simplify::SimplifyStats,
    pub holes_filled: usize,
    /// What hole filling did with each boundary loop (why the open ones stayed open).
    pub fill: crate::mesh::FillStats,
    /// What the needle and cap removal did.
    pub repair: crate::mesh::repair::RepairStats,
    pub vertices: usize,
    pub faces: usize,
    /// Faces per Gaussian of the scene (Meshfacto's leanness figure).
    pub faces_per_gaussian: f64,
    pub truncation_world: f64,
    pub seconds_render: f64,
    pub seconds_delaunay: f64,
    pub seconds_tsdf: f64,
    pub seconds_marching_tets: f64,
    /// Small pieces, simplification, hole filling, needles and caps.
    pub seconds_clean_up: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum SurfaceError {
    #[error("the scene has no Gaussians")]
    NoGaussians,
    #[error("no view to fuse depth from")]
    NoViews,
    #[error("rendering view {view}: {message}")]
    Render { view: String, message: String },
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error("the surface is empty: {0}")]
    Empty(String),
}

/// The surface of `gaussians` seen from `views` (module docs).
pub fn extract_surface(
    gaussians: &Gaussians,
    views: &[SurfaceView],
    render: &RenderOptions,
    renderer: &mut dyn FrameRenderer,
    options: &SurfaceOptions,
) -> Result<(TriMesh, SurfaceStats), SurfaceError> {
    extract_surface_with(gaussians, views, render, renderer, options, None)
}

/// As [`extract_surface`]; with `learned_sdf` (the SDF logits a mesh-phase run learned, 9 per
/// Gaussian, [`pivot_sdf`]) the pivots take those instead of a new TSDF fusion.
pub fn extract_surface_with(
    gaussians: &Gaussians,
    views: &[SurfaceView],
    render: &RenderOptions,
    renderer: &mut dyn FrameRenderer,
    options: &SurfaceOptions,
    learned_sdf: Option<&[f32]>,
) -> Result<(TriMesh, SurfaceStats), SurfaceError> {
    if gaussians.is_empty() {
        return Err(SurfaceError::NoGaussians);
    }
    if views.is_empty() {
        return Err(SurfaceError::NoViews);
    }
    let mut stats = SurfaceStats {
        gaussians: gaussians.len(),
        views: views.len(),
        ..Default::default()
    };
    let start = Instant::now();
    let mut depths = Vec::with_capacity(views.len());
    for view in views.iter().filter(|_| learned_sdf.is_none()) {
        let out = renderer
            .render_frame(gaussians, &view.cam_from_world, &view.camera, render)
            .map_err(|e| SurfaceError::Render {
                view: view.name.clone(),
                message: e.to_string(),
            })?;
        depths.push((out.median_depth, out.alpha));
    }
    stats.seconds_render = start.elapsed().as_secs_f64();

    let used = select_gaussians(gaussians, options.max_pivots / PIVOTS_PER_GAUSSIAN);
    stats.gaussians_used = used.len();
    let pivots = pivots_of(gaussians, &used, views, options.filter_3d);
    stats.pivots = pivots.positions.len();

    let start = Instant::now();
    let tets = options.delaunay.tetrahedralize(&pivots.positions)?.tets;
    stats.tets = tets.len();
    stats.seconds_delaunay = start.elapsed().as_secs_f64();

    let start = Instant::now();
    let tau = options.truncation * camera_radius(views);
    stats.truncation_world = tau;
    let (sdf, tsdf): (Vec<f64>, TsdfStats) = match learned_sdf {
        Some(logits) => (
            crate::train::mesh_loop::chain::used_sdf(logits, &used),
            TsdfStats::default(),
        ),
        None => fuse_views(&pivots.positions, views, &depths, tau, options.min_alpha),
    };
    (stats.tsdf_observed, stats.tsdf_hidden, stats.tsdf_unseen) =
        (tsdf.observed, tsdf.hidden, tsdf.unseen);
    stats.seconds_tsdf = start.elapsed().as_secs_f64();

    let start = Instant::now();
    let filter = MarchingTetsOptions {
        edge_filter_scales: options.edge_filter.then(|| pivots.extent.clone()),
    };
    let out = marching_tets(&pivots.positions, &sdf, &tets, &filter)?;
    stats.faces_filtered = out.filtered_faces;
    let mut mesh = out.mesh;
    mesh.colors = Some(
        out.vertex_edges
            .iter()
            .zip(&out.vertex_t)
            .map(|(&[i, j], &t)| {
                let (a, b) = (pivots.color[i as usize], pivots.color[j as usize]);
                [0, 1, 2].map(|c| (1.0 - t) * a[c] + t * b[c])
            })
            .collect(),
    );
    stats.faces_marching_tets = mesh.faces.len();
    stats.seconds_marching_tets = start.elapsed().as_secs_f64();
    let start = Instant::now();
    if options.min_component_faces > 0 {
        let before = mesh.faces.len();
        mesh = without_small_components(&mesh, options.min_component_faces);
        stats.faces_in_small_components = before - mesh.faces.len();
        if mesh.faces.is_empty() && before > 0 {
            return Err(SurfaceError::Empty(format!(
                "every piece of the {before}-face mesh has fewer than {} faces \
                 (min_component_faces)",
                options.min_component_faces
            )));
        }
    }
    if options.simplify_error > 0.0 {
        let simplify = crate::mesh::simplify::SimplifyOptions {
            relative_error: options.simplify_error,
            ..Default::default()
        };
        (mesh, stats.simplify) = crate::mesh::simplify::simplify(&mesh, &simplify);
    }
    if options.fill_holes > 0 {
        let (filled, fill) = crate::mesh::fill_holes(&mesh, options.fill_holes);
        (mesh, stats.holes_filled, stats.fill) = (filled, fill.filled, fill);
    }
    if options.remove_needles_and_caps {
        let classes = crate::mesh::QualityOptions::default();
        (mesh, stats.repair) = crate::mesh::repair::remove_needles_and_caps(&mesh, &classes);
    }
    if options.min_component_faces > 0 && options.simplify_error > 0.0 {
        // A collapse can pinch a few faces off.
        let before = mesh.faces.len();
        mesh = without_small_components(&mesh, options.min_component_faces);
        stats.faces_in_small_components += before - mesh.faces.len();
    }
    stats.seconds_clean_up = start.elapsed().as_secs_f64();
    stats.vertices = mesh.positions.len();
    stats.faces = mesh.faces.len();
    stats.faces_per_gaussian = stats.faces as f64 / gaussians.len() as f64;
    if mesh.faces.is_empty() {
        return Err(SurfaceError::Empty(format!(
            "no pivot edge crosses the zero level ({} pivots: {} observed, {} hidden, {} unseen)",
            stats.pivots, stats.tsdf_observed, stats.tsdf_hidden, stats.tsdf_unseen
        )));
    }
    Ok((mesh, stats))
}

/// The TSDF of `points` ([`fuse_tsdf`]) from one `(median depth, opacity)` map per view.
pub fn fuse_views(
    points: &[[f64; 3]],
    views: &[SurfaceView],
    maps: &[(Vec<f64>, Vec<f64>)],
    tau: f64,
    min_alpha: f64,
) -> (Vec<f64>, TsdfStats) {
    let depth_views: Vec<DepthView<'_>> = views
        .iter()
        .zip(maps)
        .map(|(v, (depth, alpha))| DepthView {
            cam_from_world: v.cam_from_world,
            camera: v.camera,
            depth,
            alpha,
        })
        .collect();
    fuse_tsdf(points, &depth_views, tau, min_alpha)
}

/// The largest distance of a camera centre from the centres' mean (1 for a single camera).
pub fn camera_radius(views: &[SurfaceView]) -> f64 {
    let poses: Vec<Isometry3<f64>> = views.iter().map(|v| v.cam_from_world).collect();
    let radius = crate::geometry::camera_radius(&poses);
    if radius > 0.0 {
        radius
    } else {
        1.0
    }
}

/// Indices of at most `max` Gaussians: all of them, or those of highest opacity (ties by index,
/// so the choice is deterministic), in index order.
pub fn select_gaussians(gaussians: &Gaussians, max: usize) -> Vec<usize> {
    most_opaque(&gaussians.opacity_logits, max)
}

/// [`select_gaussians`] over opacity logits (f64 here, the trainer's f32 in the mesh phase):
/// the one rule both the extraction and the mesh phase choose their pivots' Gaussians by.
pub fn most_opaque<T: Copy + Into<f64>>(opacity_logits: &[T], max: usize) -> Vec<usize> {
    let n = opacity_logits.len();
    if n <= max {
        return (0..n).collect();
    }
    let logit = |i: usize| -> f64 { opacity_logits[i].into() };
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| logit(b).total_cmp(&logit(a)).then(a.cmp(&b)));
    let mut kept: Vec<usize> = order.into_iter().take(max).collect();
    kept.sort_unstable();
    kept
}

/// A Gaussian's log-scale as its pivots use it: Mip-Splatting's 3D filter `s̃² = s² + i²` with
/// the sampling `interval`, plus the subset correction `offset`; with `∂ log s̃ / ∂ log s` per
/// axis (`s² / (s² + i²)`) and the largest filtered 3σ extent (the edge filter's scale).
pub fn filtered_log_scale(log_scale: [f64; 3], interval: f64, offset: f64) -> FilteredScale {
    let mut out = FilteredScale {
        log_scale: [0.0; 3],
        slope: [0.0; 3],
        extent: 0.0,
    };
    for (a, l) in log_scale.into_iter().enumerate() {
        let s2 = (2.0 * l).exp();
        let total = s2 + interval * interval;
        out.log_scale[a] = 0.5 * total.ln() + offset;
        out.slope[a] = s2 / total;
    }
    out.extent = 3.0 * out.log_scale.iter().fold(f64::MIN, |m, &l| m.max(l)).exp();
    out
}

/// What [`filtered_log_scale`] gives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilteredScale {
    pub log_scale: [f64; 3],
    pub slope: [f64; 3],
    pub extent: f64,
}

/// Pivots and what each inherits from its Gaussian.
pub struct Pivots {
    pub positions: Vec<[f64; 3]>,
    /// The Gaussian's largest 3σ extent (the edge filter's scale).
    pub extent: Vec<f64>,
    /// The Gaussian's base colour (SH DC), linear RGB in [0, 1].
    pub color: Vec<[f64; 3]>,
}

/// The 9 pivots of each Gaussian in `used`, with 3D-filtered scales and the subset correction.
pub fn pivots_of(
    gaussians: &Gaussians,
    used: &[usize],
    views: &[SurfaceView],
    filter_3d: f64,
) -> Pivots {
    let offset = subset_log_scale_offset(used.len(), gaussians.len());
    let mut out = Pivots {
        positions: Vec::with_capacity(used.len() * PIVOTS_PER_GAUSSIAN),
        extent: Vec::with_capacity(used.len() * PIVOTS_PER_GAUSSIAN),
        color: Vec::with_capacity(used.len() * PIVOTS_PER_GAUSSIAN),
    };
    for &i in used {
        let mean = gaussians.means[i];
        let interval = filter_3d * sampling_interval(&mean, views);
        let l = gaussians.log_scales[i];
        let filtered = filtered_log_scale([l.x, l.y, l.z], interval, offset);
        let (log_scale, extent) = (filtered.log_scale, filtered.extent);
        let dc = gaussians.sh[i][0];
        let color = dc.map(|c| (0.5 + SH_C0 * c).clamp(0.0, 1.0));
        for p in gaussian_pivots([mean.x, mean.y, mean.z], log_scale, gaussians.quats[i]) {
            out.positions.push(p);
            out.extent.push(extent);
            out.color.push(color);
        }
    }
    out
}

/// `z / f` of the nearest camera in front of which `mean` lies (0 if none): the footprint of
/// one pixel at the Gaussian's depth.
pub fn sampling_interval(mean: &Vector3<f64>, views: &[SurfaceView]) -> f64 {
    views
        .iter()
        .filter_map(|v| {
            let x = v.cam_from_world * Point3::from(*mean);
            (x.z > 0.0).then(|| x.z / v.camera.fx.max(v.camera.fy))
        })
        .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.min(d))))
        .unwrap_or(0.0)
}

/// `mesh` without the connected components of fewer than `min_faces` faces (unused vertices
/// dropped, indices compacted).
pub fn without_small_components(mesh: &TriMesh, min_faces: usize) -> TriMesh {
    let n = mesh.positions.len();
    let root = crate::mesh::trimesh::vertex_components(n, &mesh.faces);
    let mut faces_of_root = vec![0usize; n];
    let roots: Vec<usize> = mesh
        .faces
        .iter()
        .map(|f| root[f[0] as usize] as usize)
        .collect();
    roots.iter().for_each(|&r| faces_of_root[r] += 1);
    let kept: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .zip(&roots)
        .filter(|(_, &r)| faces_of_root[r] >= min_faces)
        .map(|(f, _)| *f)
        .collect();
    mesh.with_faces(&kept)
}
