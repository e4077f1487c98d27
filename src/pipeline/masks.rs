//! Object masks for the features stage: COLMAP's feature extractor reads one mask per photo
//! (`--ImageReader.mask_path`, `<photo name>.png`, features where the mask is 0 dropped), and
//! path F the same ([`crate::features::mask`]), so the features are only the object's.
//!
//! Why a user brings them: a capture whose background does not move with the object (a
//! turntable, an object turned by hand in front of a fixed camera, a museum piece photographed
//! with other visitors walking by) is not one rigid scene, and no mapper can make one model of
//! it. ethiopian-head, every second of its 66 photos: without masks COLMAP's model and ours put
//! 67% and 84% of the object points' projections inside the object's silhouettes; with its masks
//! 95.7% (COLMAP, 22 of 33 images) and 96.5% (ours, 31 of 33).
//!
//! The masks a user has are rarely in COLMAP's naming or binary: a mask is found as
//! `<photo name>.png` (COLMAP's) or `<photo stem>.png` (the first when both exist), decoded
//! whatever its format and depth (a cut-out's alpha channel is the mask when it is not opaque
//! everywhere, else the grey), and written out as 0 (below half grey: background) or 255
//! (object). The photos for training are blended onto white with the mask's grey as alpha,
//! so soft edges stay soft.

use std::path::{Path, PathBuf};

use super::features::FeatureError;

/// Grey levels at or above this are the object (half of 8-bit white), below it the background.
pub const OBJECT_THRESHOLD: u8 = 128;

/// The mask file of `photo` in `masks`: `NAME.png` (COLMAP's naming), else `STEM.png`.
pub fn find_mask(masks: &Path, photo: &Path) -> Result<PathBuf, FeatureError> {
    let name = photo
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let stem = photo
        .file_stem()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let candidates = [
        masks.join(format!("{name}.png")),
        masks.join(format!("{stem}.png")),
    ];
    candidates
        .iter()
        .find(|p| p.is_file())
        .cloned()
        .ok_or_else(|| FeatureError::Mask {
            path: masks.to_path_buf(),
            message: format!("no mask for {name} (looked for {name}.png and {stem}.png)"),
        })
}

fn size_error(path: PathBuf, (w, h): (u32, u32), (width, height): (u32, u32)) -> FeatureError {
    FeatureError::Mask {
        path,
        message: format!("{w}×{h}, but its photo is {width}×{height}"),
    }
}

/// Checks, before any work, that every photo has a mask file in `masks` ([`find_mask`]) of the
/// photo's size that decodes and keeps some of the object ([`read_object_mask`]).
pub fn check_masks(masks: &Path, photos: &[(PathBuf, u32, u32)]) -> Result<(), FeatureError> {
    check_mask_headers(masks, photos)?;
    photos
        .iter()
        .try_for_each(|photo| read_object_mask(masks, photo).map(drop))
}

/// Every photo's mask found and of the photo's size by its header: the cheap pass that fails
/// before any mask is decoded or written.
fn check_mask_headers(masks: &Path, photos: &[(PathBuf, u32, u32)]) -> Result<(), FeatureError> {
    if !masks.is_dir() {
        let what = if masks.exists() {
            "not a directory of masks"
        } else {
            "no such directory of masks"
        };
        return Err(FeatureError::Mask {
            path: masks.to_path_buf(),
            message: what.into(),
        });
    }
    photos.iter().try_for_each(|(photo, width, height)| {
        let path = find_mask(masks, photo)?;
        let (w, h) = crate::io::images::image_size(&path).map_err(|e| FeatureError::Mask {
            path: path.clone(),
            message: e.kind.to_string(),
        })?;
        if (w, h) != (*width, *height) {
            return Err(size_error(path, (w, h), (*width, *height)));
        }
        Ok(())
    })
}

/// `photo`'s mask from `masks` ([`find_mask`]), decoded (grey, or a cut-out's alpha), with its
/// size and at least one object pixel checked.
fn read_object_mask(
    masks: &Path,
    (photo, width, height): &(PathBuf, u32, u32),
) -> Result<image::GrayImage, FeatureError> {
    let path = find_mask(masks, photo)?;
    let grey = crate::io::images::read_mask8(&path).map_err(|e| FeatureError::Mask {
        path: path.clone(),
        message: e.kind.to_string(),
    })?;
    // The header's size was checked with the others; a decoder that disagrees with its
    // header is refused all the same.
    if grey.dimensions() != (*width, *height) {
        return Err(size_error(path, grey.dimensions(), (*width, *height)));
    }
    if !grey.iter().any(|&v| v >= OBJECT_THRESHOLD) {
        return Err(FeatureError::Mask {
            path,
            message: format!("keeps no pixel of its photo (none at or above {OBJECT_THRESHOLD})"),
        });
    }
    Ok(grey)
}

/// Checks a mask for every photo (found by [`find_mask`], the photo's size, some object pixels)
/// and writes them binarized to `out/<photo name>.png`; with `on_white`, also each photo
/// composited onto white by its mask (grey/255 as alpha, so soft edges stay soft) to
/// `on_white/<photo name>` (JPEG at quality 95 or PNG, by the name), which training reads:
/// the background then holds no Gaussians and the mesh is the object's. Returns `out`.
pub fn prepare_masks(
    masks: &Path,
    photos: &[(PathBuf, u32, u32)],
    out: &Path,
    on_white: Option<&Path>,
) -> Result<PathBuf, FeatureError> {
    let mask_error = |path: &Path, message: String| FeatureError::Mask {
        path: path.to_path_buf(),
        message,
    };
    // Decoded once, in the loop below ([`check`](super::check) decoded them before the run).
    check_mask_headers(masks, photos)?;
    for dir in std::iter::once(out).chain(on_white) {
        std::fs::create_dir_all(dir).map_err(|source| FeatureError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    for entry in photos {
        let photo = &entry.0;
        let mut grey = read_object_mask(masks, entry)?;
        if let Some(dir) = on_white {
            composite_on_white(photo, &grey, dir)?;
        }
        for value in grey.iter_mut() {
            *value = if *value >= OBJECT_THRESHOLD { 255 } else { 0 };
        }
        let name = photo.file_name().unwrap_or_default().to_string_lossy();
        let target = out.join(format!("{name}.png"));
        let mut bytes = Vec::new();
        grey.write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .map_err(|e| mask_error(&target, e.to_string()))?;
        crate::io::write_atomic(&target, &bytes).map_err(|source| FeatureError::Io {
            path: target.clone(),
            source,
        })?;
    }
    Ok(out.to_path_buf())
}

/// `photo` over white with `grey` as its alpha, written to `dir/<photo name>`.
fn composite_on_white(
    photo: &Path,
    grey: &image::GrayImage,
    dir: &Path,
) -> Result<(), FeatureError> {
    let mut rgb = crate::io::images::read_rgb8(photo).map_err(|e| FeatureError::Unreadable {
        path: photo.to_path_buf(),
        message: e.kind.to_string(),
    })?;
    for (pixel, alpha) in rgb.pixels_mut().zip(grey.iter()) {
        let a = u32::from(*alpha);
        for c in pixel.0.iter_mut() {
            *c = ((u32::from(*c) * a + 255 * (255 - a) + 127) / 255) as u8;
        }
    }
    let name = photo.file_name().unwrap_or_default();
    let target = dir.join(name);
    let jpeg = target
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("jpg") || e.eq_ignore_ascii_case("jpeg"));
    let mut bytes = Vec::new();
    let mut cursor = std::io::Cursor::new(&mut bytes);
    let encoded = if jpeg {
        rgb.write_with_encoder(image::codecs::jpeg::JpegEncoder::new_with_quality(
            &mut cursor,
            95,
        ))
    } else {
        rgb.write_to(&mut cursor, image::ImageFormat::Png)
    };
    encoded.map_err(|e| FeatureError::Mask {
        path: target.clone(),
        message: e.to_string(),
    })?;
    crate::io::write_atomic(&target, &bytes).map_err(|source| FeatureError::Io {
        path: target,
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_grey(path: &Path, width: u32, height: u32, value: impl Fn(u32, u32) -> u8) {
        image::GrayImage::from_fn(width, height, |x, y| image::Luma([value(x, y)]))
            .save(path)
            .unwrap();
    }

    #[test]
    fn masks_are_found_by_name_or_stem_binarized_and_checked() {
        let dir = tempfile::tempdir().unwrap();
        let (masks, out) = (dir.path().join("masks"), dir.path().join("out"));
        std::fs::create_dir_all(&masks).unwrap();
        let photos = vec![
            (dir.path().join("a.png"), 8, 4),
            (dir.path().join("b.png"), 8, 4),
        ];
        for (photo, _, _) in &photos {
            image::RgbImage::from_pixel(8, 4, image::Rgb([10, 20, 30]))
                .save(photo)
                .unwrap();
        }
        // a: COLMAP's naming, soft edge; b: same stem, an RGB mask.
        write_grey(&masks.join("a.png.png"), 8, 4, |x, _| (x * 36) as u8);
        image::RgbImage::from_fn(8, 4, |x, _| image::Rgb([if x < 2 { 255 } else { 10 }; 3]))
            .save(masks.join("b.png"))
            .unwrap();
        let on_white = dir.path().join("on_white");
        prepare_masks(&masks, &photos, &out, Some(&on_white)).unwrap();
        let a = image::open(out.join("a.png.png")).unwrap().into_luma8();
        // 36·x ≥ 128 from x = 4 on.
        let row: Vec<u8> = (0..8).map(|x| a.get_pixel(x, 1)[0]).collect();
        assert_eq!(row, [0, 0, 0, 0, 255, 255, 255, 255]);
        let b = image::open(out.join("b.png.png")).unwrap().into_luma8();
        assert_eq!(b.get_pixel(1, 0)[0], 255);
        assert_eq!(b.get_pixel(2, 0)[0], 0);
        // The photo over white, the soft mask as alpha: x = 0 is white, x = 7 (252/255) is
        // nearly the photo's colour.
        let a = image::open(on_white.join("a.png")).unwrap().into_rgb8();
        assert_eq!(a.get_pixel(0, 0).0, [255, 255, 255]);
        assert_eq!(a.get_pixel(7, 0).0, [13, 23, 33]);

        // A cut-out: white everywhere, the object in the alpha channel (x < 3).
        image::RgbaImage::from_fn(8, 4, |x, _| {
            image::Rgba([255, 255, 255, if x < 3 { 255 } else { 0 }])
        })
        .save(masks.join("e.png"))
        .unwrap();
        std::fs::copy(dir.path().join("a.png"), dir.path().join("e.png")).unwrap();
        let cut_out = vec![(dir.path().join("e.png"), 8, 4)];
        prepare_masks(&masks, &cut_out, &out, None).unwrap();
        let e = image::open(out.join("e.png.png")).unwrap().into_luma8();
        assert_eq!((e.get_pixel(2, 0)[0], e.get_pixel(3, 0)[0]), (255, 0));

        // Missing, wrong size, all background: one message naming the file.
        let missing = vec![(dir.path().join("c.jpg"), 8, 4)];
        let error = prepare_masks(&masks, &missing, &out, None)
            .unwrap_err()
            .to_string();
        assert!(error.contains("no mask for c.jpg"), "{error}");
        let wrong = vec![(dir.path().join("a.png"), 9, 4)];
        let error = prepare_masks(&masks, &wrong, &out, None)
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("a.png.png") && error.contains("photo is 9×4"),
            "{error}"
        );
        write_grey(&masks.join("d.png"), 8, 4, |_, _| 100);
        let dark = vec![(dir.path().join("d.jpg"), 8, 4)];
        let error = prepare_masks(&masks, &dark, &out, None)
            .unwrap_err()
            .to_string();
        assert!(error.contains("keeps no pixel"), "{error}");
        let error = prepare_masks(&masks.join("a.png.png"), &photos, &out, None)
            .unwrap_err()
            .to_string();
        assert!(error.contains("not a directory"), "{error}");
    }
}
