//! Rendering a splat scene from every registered camera of a COLMAP model to PNG files: the body
//! of `glomesh render`, with the renderer (GPU or the CPU reference) behind [`FrameRenderer`].

use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::Isometry3;
use serde::Serialize;

use super::camera::{Pinhole, RenderOptions};
use super::gaussians::Gaussians;
use super::images::{self, ColorMapOptions, ImageWriteError};
use super::reference::{self, RenderOutput};
use crate::camera::Camera;
use crate::io::colmap_model::{Image, SparseModel};

/// Something that renders one frame of a scene (all outputs).
pub trait FrameRenderer {
    /// Short name for reports (`"gpu: <adapter>"`, `"cpu reference"`).
    fn name(&self) -> String;
    fn render_frame(
        &mut self,
        gaussians: &Gaussians,
        cam_from_world: &Isometry3<f64>,
        camera: &Pinhole,
        options: &RenderOptions,
    ) -> Result<RenderOutput, Box<dyn std::error::Error + Send + Sync>>;
}

/// The f64 CPU reference as a [`FrameRenderer`] (slow: every Gaussian at every pixel).
pub struct CpuReference;

impl FrameRenderer for CpuReference {
    fn name(&self) -> String {
        "cpu reference (f64)".to_string()
    }

    fn render_frame(
        &mut self,
        gaussians: &Gaussians,
        cam_from_world: &Isometry3<f64>,
        camera: &Pinhole,
        options: &RenderOptions,
    ) -> Result<RenderOutput, Box<dyn std::error::Error + Send + Sync>> {
        Ok(reference::render(
            gaussians,
            cam_from_world,
            camera,
            options,
        )?)
    }
}

/// Bad input or a failed frame.
#[derive(Debug, thiserror::Error)]
pub enum RenderViewsError {
    #[error(
        "camera {camera} is {model} with distortion: only pinhole cameras can be rendered; \
         undistort the images and model first (e.g. `colmap image_undistorter`)"
    )]
    NotPinhole { camera: u32, model: &'static str },
    #[error(
        "camera {camera} is {width}x{height}: more than {MAX_RENDER_SIDE} pixels on a side is \
         not rendered (its images would not fit in memory)"
    )]
    TooLarge {
        camera: u32,
        width: u64,
        height: u64,
    },
    #[error("image {image} ({name}) uses camera {camera}, which the model does not have")]
    MissingCamera {
        image: u32,
        name: String,
        camera: u32,
    },
    #[error("rendering image {name}: {source}")]
    Render {
        name: String,
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error(
        "images {first} and {second} would both be written as {stem}.png (image names are \
         flattened to file names)"
    )]
    SameFileName {
        first: String,
        second: String,
        stem: String,
    },
    #[error(transparent)]
    Write(#[from] ImageWriteError),
    #[error(transparent)]
    Staging(#[from] crate::io::staged_dir::StagedDirError),
}

/// The pinhole intrinsics of a COLMAP camera, or an error for models with distortion.
pub fn pinhole_from_camera(camera: &Camera) -> Result<Pinhole, RenderViewsError> {
    Pinhole::from_camera(camera).ok_or(RenderViewsError::NotPinhole {
        camera: camera.id.0,
        model: camera.model.name(),
    })
}

/// Which images `render_views` writes besides RGB.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RenderViewsOptions {
    pub render: RenderOptions,
    /// Also write `<stem>.depth.png` (median depth, colour-mapped).
    pub depth: bool,
    /// Also write `<stem>.normal.png` (camera-frame normals).
    pub normals: bool,
    pub color_map: ColorMapOptions,
}

/// One rendered view.
#[derive(Clone, Debug, Serialize)]
pub struct RenderedView {
    pub image: String,
    pub files: Vec<PathBuf>,
    pub seconds: f64,
    /// Fraction of pixels with alpha ≥ 0.5.
    pub coverage: f64,
}

/// Longest image side `render_views` renders: a garbled camera size would otherwise size
/// the frame buffers (2^40 px wide asks for terabytes).
pub const MAX_RENDER_SIDE: u64 = 16_384;

/// Checks every image's camera (present, pinhole, of a renderable size) before anything is
/// rendered or written; the CLI calls it before creating a GPU context.
pub fn check_renderable(model: &SparseModel) -> Result<(), RenderViewsError> {
    render_jobs(model).map(|_| ())
}

/// An image's output file stem: its name without the extension, directories flattened
/// ("cam0/001.jpg" → "cam0_001").
fn file_stem(image: &Image) -> String {
    Path::new(&image.name)
        .with_extension("")
        .to_string_lossy()
        .replace(['/', '\\'], "_")
}

/// Whether `name` is a file `render_views` writes: a previous output directory holding only
/// these is replaced; anything else in it is a user's file, and the render is refused.
fn is_render_output(name: &str) -> bool {
    name.ends_with(".png")
}

fn render_jobs(model: &SparseModel) -> Result<Vec<(&Image, Pinhole)>, RenderViewsError> {
    let mut jobs = Vec::new();
    let mut stems = std::collections::HashMap::new();
    for image in model.images.values() {
        let camera =
            model
                .cameras
                .get(&image.camera_id)
                .ok_or_else(|| RenderViewsError::MissingCamera {
                    image: image.id.0,
                    name: image.name.clone(),
                    camera: image.camera_id.0,
                })?;
        if camera.width > MAX_RENDER_SIDE || camera.height > MAX_RENDER_SIDE {
            return Err(RenderViewsError::TooLarge {
                camera: camera.id.0,
                width: camera.width,
                height: camera.height,
            });
        }
        // Two images of one stem would overwrite each other's PNG without a word.
        if let Some(first) = stems.insert(file_stem(image), &image.name) {
            return Err(RenderViewsError::SameFileName {
                first: first.clone(),
                second: image.name.clone(),
                stem: file_stem(image),
            });
        }
        jobs.push((image, pinhole_from_camera(camera)?));
    }
    Ok(jobs)
}

/// Renders every registered image of `model` (in image-id order) into `out_dir`, one PNG per
/// output, named after the image with its extension replaced. All or none: the PNGs go to a
/// temp sibling of `out_dir` that replaces it when every view is written
/// ([`crate::io::staged_dir`]), so a failure leaves a previous `out_dir` as it was; an
/// `out_dir` holding anything but PNGs is refused.
pub fn render_views(
    gaussians: &Gaussians,
    model: &SparseModel,
    out_dir: &Path,
    options: &RenderViewsOptions,
    renderer: &mut dyn FrameRenderer,
) -> Result<Vec<RenderedView>, RenderViewsError> {
    let jobs = render_jobs(model)?;
    let staged = crate::io::staged_dir::StagedDir::new(out_dir, &is_render_output)?;
    let mut views = Vec::new();
    for (image, pinhole) in jobs {
        let mut view = render_view(gaussians, image, &pinhole, staged.path(), options, renderer)?;
        // Reported where they will be once committed.
        for file in &mut view.files {
            if let Some(name) = file.file_name() {
                *file = out_dir.join(name);
            }
        }
        views.push(view);
    }
    staged.commit()?;
    Ok(views)
}

/// Renders one view and writes its PNGs into `dir`.
fn render_view(
    gaussians: &Gaussians,
    image: &Image,
    pinhole: &Pinhole,
    dir: &Path,
    options: &RenderViewsOptions,
    renderer: &mut dyn FrameRenderer,
) -> Result<RenderedView, RenderViewsError> {
    let start = Instant::now();
    let out = renderer
        .render_frame(gaussians, &image.cam_from_world, pinhole, &options.render)
        .map_err(|source| RenderViewsError::Render {
            name: image.name.clone(),
            source,
        })?;
    let seconds = start.elapsed().as_secs_f64();
    let stem = file_stem(image);
    let (w, h) = (pinhole.width, pinhole.height);
    let mut files = vec![dir.join(format!("{stem}.png"))];
    images::write_png(&files[0], w, h, &images::rgb_pixels(&out))?;
    if options.depth {
        let path = dir.join(format!("{stem}.depth.png"));
        let pixels = images::depth_pixels(&out, true, &options.color_map);
        images::write_png(&path, w, h, &pixels)?;
        files.push(path);
    }
    if options.normals {
        let path = dir.join(format!("{stem}.normal.png"));
        images::write_png(
            &path,
            w,
            h,
            &images::normal_pixels(&out, &options.color_map),
        )?;
        files.push(path);
    }
    let covered = out.alpha.iter().filter(|&&a| a >= 0.5).count();
    Ok(RenderedView {
        image: image.name.clone(),
        files,
        seconds,
        coverage: covered as f64 / out.alpha.len().max(1) as f64,
    })
}
