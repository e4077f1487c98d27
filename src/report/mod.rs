//! `RUN/report.html`: one self-contained page about a `glomesh reconstruct` run (every picture
//! embedded as a base64 data URI, charts as inline SVG, no external asset), for a person to look
//! at rather than read. Sections, each a `<section id=...>` ([`SECTION_IDS`]):
//!
//! - `summary`: photos, registered cameras, held-out PSNR, mesh size, links to the outputs;
//! - `inputs`: photo thumbnails;
//! - `cameras`: cameras and sparse points from above and from the side ([`scene`]);
//! - `held-out`: held-out photos beside their renders from the trained poses ([`views`]);
//! - `depth-normals`: those views' median depth and normals, colour-mapped;
//! - `mesh`: the mesh shaded and as wireframe, degenerate faces red;
//! - `curves`: held-out PSNR and SSIM (and the training loss where recorded) over the steps;
//! - `quality`, `training`: the mesh quality table and the training metrics;
//! - `stages`, `memory`: time per stage (the manifests) and peak memory.
//!
//! [`write_run_report`] is the one call; it needs the GPU only to render the held-out views.

pub mod data;
pub mod plot;
pub mod scene;
pub mod sections;
pub mod views;

use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use crate::gpu::GpuContext;
use crate::mesh::face_class::classify_face;
use crate::mesh::report_html::{escape, render_png_styled, RenderStyle};
use crate::splat::render_views::FrameRenderer;
use crate::surface::run_dir::read_run_dir;

/// The ids of the page's sections, in order.
pub const SECTION_IDS: [&str; 11] = [
    "summary",
    "inputs",
    "cameras",
    "held-out",
    "depth-normals",
    "mesh",
    "curves",
    "quality",
    "training",
    "stages",
    "memory",
];

/// Sizes of the report's pictures.
#[derive(Clone, Debug, PartialEq)]
pub struct ReportOptions {
    /// Width of the photo thumbnails, pixels (160: lean page, still recognizable).
    pub thumbnail_width: u32,
    /// Most thumbnails; above it an even spread of the photos is shown (48).
    pub max_thumbnails: usize,
    /// Most held-out views shown (8).
    pub max_views: usize,
    /// Largest width of a held-out picture, pixels (they are rendered at the training
    /// resolution, then shrunk to this if wider; 256: four fit a 1,200 px page).
    pub view_width: u32,
    /// Mesh pictures, pixels (520×390: two side by side).
    pub mesh_width: u32,
    pub mesh_height: u32,
    /// Most sparse points drawn per scene plot (3,000: SVG circles, ~100 bytes each).
    pub max_points: usize,
    /// JPEG quality of photos and renders, 1–100 (85).
    pub jpeg_quality: u8,
}

impl Default for ReportOptions {
    fn default() -> Self {
        Self {
            thumbnail_width: 160,
            max_thumbnails: 48,
            max_views: 8,
            view_width: 256,
            mesh_width: 520,
            mesh_height: 390,
            max_points: 3000,
            jpeg_quality: 85,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{}: not a reconstruct run directory (no {missing}); make one with `glomesh reconstruct`", dir.display())]
    NotARun { dir: PathBuf, missing: &'static str },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {message}", path.display())]
    Parse { path: PathBuf, message: String },
    #[error("encoding the picture of {what}: {message}")]
    Encode { what: String, message: String },
    #[error("held-out photos: {0}")]
    Photo(String),
    #[error("held-out split: {0}")]
    Split(String),
    #[error("rendering held-out view {view}: {message}")]
    Render { view: String, message: String },
    #[error(transparent)]
    RunDir(#[from] crate::surface::run_dir::RunDirError),
    #[error(transparent)]
    Model(#[from] crate::io::colmap_model::ModelError),
    #[error(transparent)]
    Image(#[from] crate::io::images::ImageError),
    #[error(transparent)]
    Mesh(#[from] crate::mesh::MeshError),
    #[error(transparent)]
    Gpu(#[from] crate::splat::gpu::error::SplatGpuError),
}

/// Writes `run/report.html` for the reconstruct run in `run` whose photos are in `images`, with
/// the held-out views rendered on `ctx`; returns its path.
pub fn write_run_report(
    ctx: &GpuContext,
    run: &Path,
    images: &Path,
) -> Result<PathBuf, ReportError> {
    let mut frames = crate::splat::gpu::renderer::GpuFrames {
        ctx,
        renderer: crate::splat::gpu::renderer::GpuRenderer::new(ctx)?,
    };
    write_run_report_with(run, images, &ReportOptions::default(), &mut frames)
}

/// [`write_run_report`] with any renderer and options.
pub fn write_run_report_with(
    run: &Path,
    images: &Path,
    options: &ReportOptions,
    renderer: &mut dyn FrameRenderer,
) -> Result<PathBuf, ReportError> {
    let page = run_report_html(run, images, options, renderer)?;
    let path = run.join("report.html");
    crate::io::write_atomic(&path, page.as_bytes()).map_err(|source| ReportError::Io {
        path: path.clone(),
        source,
    })?;
    Ok(path)
}

/// After load, `<body data-images="decoded/total">`: a headless browser's DOM dump then tells
/// whether every embedded picture decoded (tests/report.rs); inert for a reader.
const IMAGE_CHECK: &str = "addEventListener('load',()=>{const i=[...document.images];\
document.body.dataset.images=i.filter(x=>x.complete&&x.naturalWidth>0).length+'/'+i.length})";

/// The page (module docs).
pub fn run_report_html(
    run: &Path,
    images: &Path,
    options: &ReportOptions,
    renderer: &mut dyn FrameRenderer,
) -> Result<String, ReportError> {
    data::check_run(run)?;
    let metrics = data::read_metrics(run)?;
    let doc = data::read_quality(run)?;
    let trained = read_run_dir(&run.join(data::TRAIN_DIR))?;
    let photos = data::list_photos(images)?;
    let thumbs = data::spread(photos.len(), options.max_thumbnails)
        .into_iter()
        .map(|i| {
            let name = photos[i]
                .file_name()
                .map(|n| n.to_string_lossy().into_owned());
            Ok((
                name.unwrap_or_default(),
                views::thumbnail(&photos[i], options)?,
            ))
        })
        .collect::<Result<Vec<_>, ReportError>>()?;
    let all_held_out = views::held_out_names(
        &trained,
        &ReportOptions {
            max_views: usize::MAX,
            ..options.clone()
        },
    )?;
    let shown = views::held_out_names(&trained, options)?;
    let held_out = views::render_held_out(run, &trained, images, &shown, renderer, options)?;

    let mut body = String::new();
    body.push_str(&summary(
        run,
        &metrics,
        &doc,
        photos.len(),
        trained.views.len(),
    ));
    body.push_str(&sections::inputs(&thumbs, photos.len()));
    body.push_str(&cameras_section(run, &all_held_out, options)?);
    if let Some(comparison) = data::read_colmap_comparison(run) {
        body.push_str(&sections::colmap_comparison(&comparison));
    }
    body.push_str(&sections::held_out(
        &held_out,
        &metrics,
        all_held_out.len(),
        trained.config.train.split.every,
    ));
    body.push_str(&sections::depth_normals(&held_out));
    body.push_str(&mesh_section(run, &doc, options)?);
    body.push_str(&sections::curves(&metrics));
    body.push_str(&sections::quality(&doc));
    body.push_str(&sections::training(&metrics));
    body.push_str(&sections::stages(&data::stage_times(run)));
    body.push_str(&sections::memory(
        &metrics,
        crate::train::report::peak_rss_mib(),
    ));
    let title = format!("glomesh reconstruction: {}", run.display());
    Ok(format!(
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>body{{font-family:sans-serif;margin:24px;color:#222;max-width:1180px}}section{{margin:0 0 28px}}h2{{border-bottom:1px solid #ddd;padding-bottom:4px}}table{{border-collapse:collapse;margin:8px 0}}th,td{{border:1px solid #ccc;padding:3px 8px;text-align:left}}td{{font-family:monospace}}.problems li{{color:#b00}}img{{border:1px solid #ccc;display:block}}figure{{margin:0;display:inline-block;vertical-align:top}}figcaption{{font-size:12px;color:#555}}.grid{{display:flex;flex-wrap:wrap;gap:8px;align-items:flex-start}}</style>
</head><body>
<h1>{title}</h1>
{body}<script>{IMAGE_CHECK}</script></body></html>
"#,
        title = escape(&title),
    ))
}

fn summary(
    run: &Path,
    m: &data::TrainMetrics,
    doc: &crate::mesh::report::QualityDocument,
    photos: usize,
    registered: usize,
) -> String {
    let link = |name: &str| {
        if run.join(name).exists() {
            format!(r#"<a href="{0}">{0}</a>"#, escape(name))
        } else {
            String::new()
        }
    };
    format!(
        "<section id=\"summary\"><p>{registered} of {photos} photos registered; {} Gaussians \
         after {} steps; held-out PSNR {:.2} dB, SSIM {:.3}; mesh {} vertices, {} faces ({}). \
         Outputs: {} {} {}.</p></section>\n",
        m.num_gaussians,
        m.steps,
        m.held_out.mean_psnr,
        m.held_out.mean_ssim,
        doc.report.vertex_count,
        doc.report.face_count,
        if doc.problems.is_empty() {
            "no problems".to_string()
        } else {
            escape(&doc.problems.join("; "))
        },
        link("mesh.obj"),
        link("mesh.glb"),
        link("04-mesh/mesh.obj.quality.html"),
    )
}

fn cameras_section(
    run: &Path,
    held_out: &[String],
    options: &ReportOptions,
) -> Result<String, ReportError> {
    let model = crate::io::colmap_model::read_model(run.join(data::TRAIN_DIR).join("sparse"))?;
    let cams: Vec<scene::PlotCamera> = model
        .images
        .values()
        .map(|im| scene::PlotCamera {
            name: im.name.clone(),
            cam_from_world: im.cam_from_world,
            held_out: held_out.contains(&im.name),
        })
        .collect();
    let points: Vec<(Vector3<f64>, [u8; 3])> =
        model.points.values().map(|p| (p.xyz, p.rgb)).collect();
    let positions: Vec<Vector3<f64>> = points.iter().map(|p| p.0).collect();
    let frame = scene::plot_frame(&cams, &positions);
    let svg =
        |title, plane| scene::scene_svg(title, &frame, plane, &cams, &points, options.max_points);
    Ok(sections::cameras(
        &svg("From above", scene::ViewPlane::Top),
        &svg("From the side", scene::ViewPlane::Side),
        cams.len(),
        cams.iter().filter(|c| c.held_out).count(),
        points.len(),
        points.len().min(options.max_points),
    ))
}

fn mesh_section(
    run: &Path,
    doc: &crate::mesh::report::QualityDocument,
    options: &ReportOptions,
) -> Result<String, ReportError> {
    let mesh = crate::mesh::read_mesh(run.join(data::MESH_OBJ))?;
    // The thresholds the quality report counted with, so the red faces are the ones it counts.
    let quality = crate::mesh::QualityOptions {
        needle_ratio: doc.report.degenerate.needle_ratio,
        cap_angle_deg: doc.report.degenerate.cap_angle_deg,
        ..Default::default()
    };
    let th = quality.face_thresholds();
    let nv = mesh.positions.len();
    let highlight: Vec<bool> = mesh
        .faces
        .iter()
        .map(|f| {
            f.iter().all(|&v| {
                (v as usize) < nv && mesh.positions[v as usize].iter().all(|c| c.is_finite())
            }) && classify_face(f.map(|v| mesh.positions[v as usize]), &th).any()
        })
        .collect();
    let red = highlight.iter().filter(|&&h| h).count();
    let (w, h) = (options.mesh_width, options.mesh_height);
    let picture = |style| -> Result<views::Picture, ReportError> {
        Ok(views::png_uri(
            &render_png_styled(&mesh, &highlight, w, h, style)?,
            w,
            h,
        ))
    };
    Ok(sections::mesh(
        &picture(RenderStyle::Shaded)?,
        &picture(RenderStyle::Wireframe)?,
        doc,
        red,
    ))
}
