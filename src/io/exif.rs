//! A focal-length prior from a photo's EXIF, as COLMAP 3.8's image reader makes one
//! (`Bitmap::ExifFocalLength`): the 35 mm-equivalent focal length f₃₅ gives f = f₃₅/35 · max(w, h)
//! pixels. COLMAP's other two routes (the focal in mm with a sensor-width table by camera model,
//! or the focal-plane resolution) are not taken: photos without f₃₅ get no prior.

use std::path::Path;

/// The focal length in pixels of a `width`×`height` photo, if its EXIF has a positive
/// `FocalLengthIn35mmFilm`; `None` for no EXIF, no such tag, or a file that is not JPEG/TIFF/PNG/…
pub fn focal_prior_px(path: &Path, width: u32, height: u32) -> Option<f64> {
    let file = std::fs::File::open(path).ok()?;
    let exif = exif::Reader::new()
        .read_from_container(&mut std::io::BufReader::new(file))
        .ok()?;
    let field = exif.get_field(exif::Tag::FocalLengthIn35mmFilm, exif::In::PRIMARY)?;
    let f35 = field.value.get_uint(0)?;
    (f35 > 0).then(|| f64::from(f35) / 35.0 * f64::from(width.max(height)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lund_photos_carry_a_35mm_focal_and_renders_none() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures");
        // Their EXIF says 35 mm equivalent: the prior COLMAP put in fixtures/lund-mini/database.db.
        let f = focal_prior_px(&root.join("lund-mini/images/01.jpg"), 512, 384).unwrap();
        assert!((f - 512.0).abs() < 1e-9);
        assert_eq!(
            focal_prior_px(&root.join("spot-mini/images/view_000.png"), 400, 400),
            None
        );
        assert_eq!(focal_prior_px(&root.join("no/such.jpg"), 10, 10), None);
    }
}
