//! The report's pictures: photo thumbnails, and the held-out views (photo as training saw it,
//! render, depth, normals) rendered from the trained poses at the training resolution. Every
//! picture is encoded in memory and embedded as a data URI.

use std::path::Path;

use image::{imageops::FilterType, ImageEncoder, RgbImage};

use super::{ReportError, ReportOptions};
use crate::io::colmap_model::{read_model, SparseModel};
use crate::mesh::report_html::base64;
use crate::splat::images::{depth_pixels, normal_pixels, rgb_pixels, ColorMapOptions};
use crate::splat::render_views::FrameRenderer;
use crate::surface::run_dir::TrainedRun;
use crate::train::split::Split;

/// An encoded picture ready for an `<img>`.
#[derive(Clone, Debug)]
pub struct Picture {
    /// `data:image/...;base64,...`
    pub uri: String,
    pub width: u32,
    pub height: u32,
}

fn encode_error(what: &str, e: image::ImageError) -> ReportError {
    ReportError::Encode {
        what: what.to_string(),
        message: e.to_string(),
    }
}

/// `image` as a JPEG data URI (photographs and renders: a fifth of a PNG's size).
pub fn jpeg(what: &str, image: &RgbImage, quality: u8) -> Result<Picture, ReportError> {
    let mut bytes = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality)
        .write_image(
            image.as_raw(),
            image.width(),
            image.height(),
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| encode_error(what, e))?;
    Ok(Picture {
        uri: format!("data:image/jpeg;base64,{}", base64(&bytes)),
        width: image.width(),
        height: image.height(),
    })
}

/// PNG bytes as a data URI (flat-coloured pictures: the mesh renders).
pub fn png_uri(png: &[u8], width: u32, height: u32) -> Picture {
    Picture {
        uri: format!("data:image/png;base64,{}", base64(png)),
        width,
        height,
    }
}

/// `image` scaled down to at most `max_width` wide (never up), aspect kept.
pub fn fit_width(image: RgbImage, max_width: u32) -> RgbImage {
    if image.width() <= max_width || max_width == 0 {
        return image;
    }
    let h = (u64::from(image.height()) * u64::from(max_width) / u64::from(image.width())).max(1);
    image::imageops::resize(&image, max_width, h as u32, FilterType::Triangle)
}

/// A thumbnail of the photo at `path`.
pub fn thumbnail(path: &Path, options: &ReportOptions) -> Result<Picture, ReportError> {
    let photo = crate::io::images::read_rgb8(path)?;
    // Shrink by an integer factor with the fast filter first: full-size photos are large.
    let coarse = (photo.width() / options.thumbnail_width.max(1) / 2).max(1);
    let photo = if coarse > 1 {
        image::imageops::resize(
            &photo,
            photo.width() / coarse,
            (photo.height() / coarse).max(1),
            FilterType::Nearest,
        )
    } else {
        photo
    };
    let name = path.display().to_string();
    jpeg(
        &name,
        &fit_width(photo, options.thumbnail_width),
        options.jpeg_quality,
    )
}

/// One held-out view's pictures.
pub struct HeldOutView {
    pub name: String,
    pub photo: Picture,
    pub render: Picture,
    pub depth: Picture,
    pub normal: Picture,
    /// Fraction of pixels the splats cover (alpha ≥ the colour map's minimum).
    pub coverage: f64,
}

fn rgb_image(
    what: &str,
    width: usize,
    height: usize,
    pixels: Vec<u8>,
) -> Result<RgbImage, ReportError> {
    RgbImage::from_raw(width as u32, height as u32, pixels).ok_or_else(|| ReportError::Encode {
        what: what.to_string(),
        message: format!("pixel buffer does not hold {width}x{height} RGB pixels"),
    })
}

/// The names of the held-out views (training's split of `run`'s images), at most
/// `options.max_views` of them, evenly spread.
pub fn held_out_names(
    run: &TrainedRun,
    options: &ReportOptions,
) -> Result<Vec<String>, ReportError> {
    let names: Vec<&str> = run.views.iter().map(|v| v.name.as_str()).collect();
    let split = Split::by_name(&names, &run.config.train.split)
        .map_err(|e| ReportError::Split(e.to_string()))?;
    Ok(super::data::spread(split.test.len(), options.max_views)
        .into_iter()
        .map(|k| names[split.test[k]].to_string())
        .collect())
}

/// The photos of `names` as training saw them: undistorted with the SfM model's cameras (the
/// trained model in 03-train/sparse is already pinhole, so it cannot undistort) and
/// downscaled by the training factor, through training's own loader.
fn training_photos(
    run_dir: &Path,
    run: &TrainedRun,
    images: &Path,
    names: &[String],
) -> Result<Vec<RgbImage>, ReportError> {
    let sfm = run_dir.join(super::data::SFM_MODEL);
    let model = if sfm.is_dir() {
        read_model(&sfm)?
    } else {
        read_model(run_dir.join(super::data::TRAIN_DIR).join("sparse"))?
    };
    let wanted = SparseModel {
        images: model
            .images
            .iter()
            .filter(|(_, im)| names.contains(&im.name))
            .map(|(id, im)| (*id, im.clone()))
            .collect(),
        ..model.clone()
    };
    let loaded = crate::train::views::load_views(&wanted, images, &run.config.views)
        .map_err(|e| ReportError::Photo(e.to_string()))?;
    names
        .iter()
        .map(|name| {
            let view = loaded.iter().find(|v| &v.name == name).ok_or_else(|| {
                ReportError::Photo(format!(
                    "{}: no image {name} in the SfM model",
                    sfm.display()
                ))
            })?;
            let px: Vec<u8> = view
                .target
                .iter()
                .flat_map(|p| [p[0], p[1], p[2]].map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8))
                .collect();
            rgb_image(name, view.camera.width, view.camera.height, px)
        })
        .collect()
}

/// Renders each of `names` from its trained pose at the training resolution, beside its photo.
pub fn render_held_out(
    run_dir: &Path,
    run: &TrainedRun,
    images: &Path,
    names: &[String],
    renderer: &mut dyn FrameRenderer,
    options: &ReportOptions,
) -> Result<Vec<HeldOutView>, ReportError> {
    let photos = training_photos(run_dir, run, images, names)?;
    let colors = ColorMapOptions::default();
    let q = options.jpeg_quality;
    let w = options.view_width;
    let mut out = Vec::with_capacity(names.len());
    for (name, photo) in names.iter().zip(photos) {
        let view = run
            .views
            .iter()
            .find(|v| &v.name == name)
            .ok_or_else(|| ReportError::Photo(format!("no trained view {name}")))?;
        let frame = renderer
            .render_frame(
                &run.gaussians,
                &view.cam_from_world,
                &view.camera,
                &run.render,
            )
            .map_err(|e| ReportError::Render {
                view: name.clone(),
                message: e.to_string(),
            })?;
        let (fw, fh) = (frame.width, frame.height);
        let covered = frame
            .alpha
            .iter()
            .filter(|&&a| a >= colors.min_alpha)
            .count();
        out.push(HeldOutView {
            name: name.clone(),
            photo: jpeg(name, &fit_width(photo, w), q)?,
            render: jpeg(
                name,
                &fit_width(rgb_image(name, fw, fh, rgb_pixels(&frame))?, w),
                q,
            )?,
            depth: jpeg(
                name,
                &fit_width(
                    rgb_image(name, fw, fh, depth_pixels(&frame, true, &colors))?,
                    w,
                ),
                q,
            )?,
            normal: jpeg(
                name,
                &fit_width(rgb_image(name, fw, fh, normal_pixels(&frame, &colors))?, w),
                q,
            )?,
            coverage: covered as f64 / frame.alpha.len().max(1) as f64,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jpeg_uri_decodes_to_the_image_size() {
        let img = RgbImage::from_fn(40, 30, |x, y| {
            image::Rgb([(x * 6) as u8, (y * 8) as u8, 90])
        });
        let pic = jpeg("t", &fit_width(img, 20), 85).expect("encode");
        assert_eq!((pic.width, pic.height), (20, 15));
        let b64 = pic
            .uri
            .strip_prefix("data:image/jpeg;base64,")
            .expect("prefix");
        assert!(b64.len() > 100);
        // The first three bytes of a JPEG (FF D8 FF) are "/9j/" in base64.
        assert!(b64.starts_with("/9j/"), "{}", &b64[..8]);
    }

    #[test]
    fn fit_width_never_enlarges() {
        let img = RgbImage::new(10, 5);
        assert_eq!(fit_width(img.clone(), 160).dimensions(), (10, 5));
        assert_eq!(
            fit_width(RgbImage::new(400, 300), 160).dimensions(),
            (160, 120)
        );
    }
}
