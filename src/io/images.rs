//! Reading photos, and checking that a model's or database's images exist with their cameras'
//! sizes.

use std::path::{Path, PathBuf};

use crate::camera::Camera;

/// The photos directly in `dir` (`.jpg`, `.jpeg`, `.png` in any case; subfolders are not read),
/// sorted by name.
pub fn photos_in(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let ext = p
                .extension()
                .and_then(|e| e.to_str())
                .map(str::to_ascii_lowercase);
            p.is_file() && matches!(ext.as_deref(), Some("jpg" | "jpeg" | "png"))
        })
        .collect();
    paths.sort();
    Ok(paths)
}

/// An image-file error, naming the file.
#[derive(Debug, thiserror::Error)]
#[error("{}: {kind}", path.display())]
pub struct ImageError {
    pub path: PathBuf,
    pub kind: ImageErrorKind,
}

#[derive(Debug, thiserror::Error)]
pub enum ImageErrorKind {
    #[error("no such file")]
    NotFound,
    #[error("is a directory, expected an image file")]
    IsDirectory,
    #[error("cannot decode: {}", one_line(&.0.to_string()))]
    Decode(#[from] image::ImageError),
    #[error("{0}")]
    Io(std::io::Error),
    #[error("truncated: the JPEG data ends before its end-of-image marker")]
    TruncatedJpeg,
    #[error(
        "declares {width}x{height} pixels in a file of {bytes} bytes, more than any photo \
         compresses to (at most {MAX_PIXELS_PER_BYTE} pixels a byte beyond {MIN_PIXEL_BUDGET}); \
         refused before decoding"
    )]
    TooManyPixels { width: u32, height: u32, bytes: u64 },
    #[error("image is {width}x{height} but camera {camera_id} is {camera_width}x{camera_height}")]
    SizeMismatch {
        width: u32,
        height: u32,
        camera_id: u32,
        camera_width: u64,
        camera_height: u64,
    },
}

/// Decoder messages may span lines; the CLI prints one line per error.
fn one_line(message: &str) -> String {
    message
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

fn error(path: &Path, kind: ImageErrorKind) -> ImageError {
    ImageError {
        path: path.to_path_buf(),
        kind,
    }
}

fn exists(path: &Path) -> Result<(), ImageError> {
    if path.is_dir() {
        Err(error(path, ImageErrorKind::IsDirectory))
    } else if !path.exists() {
        Err(error(path, ImageErrorKind::NotFound))
    } else {
        super::check_input_file(path).map_err(|e| error(path, ImageErrorKind::Io(e)))
    }
}

/// True when JPEG `bytes` end their last scan with an end-of-image marker. Inside
/// entropy-coded data a 0xFF is always followed by 0x00 or a restart marker, so the last
/// start-of-scan (FF DA) is the main image's last scan (an EXIF thumbnail's come before it),
/// and a complete file has FF D9 after it. The decoder fills a cut file's missing rows with
/// grey without an error, which trained on silently.
fn jpeg_is_complete(bytes: &[u8]) -> bool {
    let last_scan = bytes.windows(2).rposition(|w| w == [0xFF, 0xDA]);
    match last_scan {
        Some(at) => bytes[at..].windows(2).any(|w| w == [0xFF, 0xD9]),
        None => false,
    }
}

/// The file's bytes and a reader over them (format from the content), after the checks that
/// the decoders do not make: a regular file, and a JPEG that is not cut short.
fn open(path: &Path) -> Result<Reader, ImageError> {
    Ok(open_sized(path)?.0)
}

/// A reader over a file's bytes in memory.
type Reader = image::ImageReader<std::io::Cursor<Vec<u8>>>;

/// [`open`] and the file's size in bytes.
fn open_sized(path: &Path) -> Result<(Reader, u64), ImageError> {
    exists(path)?;
    let bytes = super::read_input(path).map_err(|e| error(path, ImageErrorKind::Io(e)))?;
    if bytes.starts_with(&[0xFF, 0xD8]) && !jpeg_is_complete(&bytes) {
        return Err(error(path, ImageErrorKind::TruncatedJpeg));
    }
    let len = bytes.len() as u64;
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| error(path, ImageErrorKind::Io(e)))?;
    Ok((reader, len))
}

/// Pixels a decoded image may have per byte of its file: deflate stops near 1000:1 on bytes (about
/// 250 RGBA pixels a byte) and a flat JPEG near 100 pixels a byte, so a header that declares
/// more is not an image of that file, and decoding it would allocate on the header's word
/// (a few hundred bytes asked for gigabytes).
pub const MAX_PIXELS_PER_BYTE: u64 = 1024;

/// Pixels any file may declare whatever its size (4 MP: small files of real images pass).
pub const MIN_PIXEL_BUDGET: u64 = 1 << 22;

fn decode(path: &Path) -> Result<image::DynamicImage, ImageError> {
    let (reader, bytes) = open_sized(path)?;
    let decoder = reader.into_decoder().map_err(|e| error(path, e.into()))?;
    let (width, height) = image::ImageDecoder::dimensions(&decoder);
    if u64::from(width) * u64::from(height) > MAX_PIXELS_PER_BYTE * bytes + MIN_PIXEL_BUDGET {
        return Err(error(
            path,
            ImageErrorKind::TooManyPixels {
                width,
                height,
                bytes,
            },
        ));
    }
    image::DynamicImage::from_decoder(decoder).map_err(|e| error(path, e.into()))
}

/// Decodes `path` to 8-bit RGB (alpha dropped, grey expanded).
pub fn read_rgb8(path: impl AsRef<Path>) -> Result<image::RgbImage, ImageError> {
    Ok(decode(path.as_ref())?.into_rgb8())
}

/// Decodes a mask to 8-bit grey: its alpha channel where it has one that is not opaque
/// everywhere (a cut-out), else its grey (colour to luma).
pub fn read_mask8(path: impl AsRef<Path>) -> Result<image::GrayImage, ImageError> {
    let image = decode(path.as_ref())?;
    if image.color().has_alpha() {
        let rgba = image.to_rgba8();
        if rgba.pixels().any(|p| p[3] < 255) {
            let (w, h) = rgba.dimensions();
            return Ok(image::GrayImage::from_fn(w, h, |x, y| {
                image::Luma([rgba.get_pixel(x, y)[3]])
            }));
        }
    }
    Ok(image.into_luma8())
}

/// Decodes `path` to RGB f32 in [0, 1] (sRGB values as stored, no linearization).
pub fn read_rgb_f32(path: impl AsRef<Path>) -> Result<image::Rgb32FImage, ImageError> {
    Ok(decode(path.as_ref())?.into_rgb32f())
}

/// Decodes `path` to RGBA f32 in [0, 1] (alpha 1 where the file has none).
pub fn read_rgba_f32(path: impl AsRef<Path>) -> Result<image::Rgba32FImage, ImageError> {
    Ok(decode(path.as_ref())?.into_rgba32f())
}

/// Width and height from the file header, without decoding the pixels (a cut JPEG is
/// refused all the same: the size check is what `--images` checks rely on).
pub fn image_size(path: impl AsRef<Path>) -> Result<(u32, u32), ImageError> {
    let path = path.as_ref();
    open(path)?
        .into_dimensions()
        .map_err(|e| error(path, e.into()))
}

/// Checks that each `(name, camera)` has a file `dir/name` whose size is the camera's; returns
/// how many were checked.
pub fn check_image_sizes<'a>(
    dir: &Path,
    images: impl IntoIterator<Item = (&'a str, &'a Camera)>,
) -> Result<usize, ImageError> {
    let mut checked = 0;
    for (name, camera) in images {
        let path = dir.join(name);
        let (width, height) = image_size(&path)?;
        if u64::from(width) != camera.width || u64::from(height) != camera.height {
            return Err(error(
                &path,
                ImageErrorKind::SizeMismatch {
                    width,
                    height,
                    camera_id: camera.id.0,
                    camera_width: camera.width,
                    camera_height: camera.height,
                },
            ));
        }
        checked += 1;
    }
    Ok(checked)
}

/// Checks every registered image of `model` against `dir` (see [`check_image_sizes`]).
pub fn check_model_images(
    model: &super::colmap_model::SparseModel,
    dir: &Path,
) -> Result<usize, ImageError> {
    // read_model validated that every image's camera exists; skip any that do not anyway.
    check_image_sizes(
        dir,
        model.images.values().filter_map(|image| {
            model
                .cameras
                .get(&image.camera_id)
                .map(|camera| (image.name.as_str(), camera))
        }),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixture_image() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini/images/01.jpg")
    }

    #[test]
    fn reads_fixture_photo_as_u8_and_f32() {
        let rgb8 = read_rgb8(fixture_image()).unwrap();
        let rgbf = read_rgb_f32(fixture_image()).unwrap();
        assert_eq!(rgb8.dimensions(), (512, 384));
        assert_eq!(image_size(fixture_image()).unwrap(), (512, 384));
        for (x, y) in [(0, 0), (100, 200), (511, 383)] {
            for c in 0..3 {
                let a = f32::from(rgb8.get_pixel(x, y)[c]) / 255.0;
                assert!((rgbf.get_pixel(x, y)[c] - a).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn a_header_beyond_the_file_is_refused_before_decoding() {
        // The fixture JPEG with its frame header (SOF0) saying 65535×12291 pixels, as a fuzzed
        // input did: decoding it asked for 2.6 GB.
        let mut bytes = std::fs::read(fixture_image()).unwrap();
        let sof = bytes
            .windows(2)
            .position(|w| w == [0xFF, 0xC0])
            .expect("a baseline JPEG");
        bytes[sof + 5..sof + 9].copy_from_slice(&[0x30, 0x03, 0xFF, 0xFF]);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("huge.jpg");
        std::fs::write(&path, &bytes).unwrap();
        assert_eq!(
            image_size(&path).unwrap(),
            (65535, 12291),
            "the header reads"
        );
        let err = read_rgba_f32(&path).unwrap_err().to_string();
        assert!(
            err.contains("huge.jpg") && err.contains("65535x12291") && err.contains("refused"),
            "{err}"
        );
        assert!(
            read_rgba_f32(fixture_image()).is_ok(),
            "a real photo is under the bound"
        );
    }

    #[test]
    fn missing_file_names_the_file() {
        let err = read_rgb8("/nonexistent/x.png").unwrap_err().to_string();
        assert_eq!(err, "/nonexistent/x.png: no such file");
    }
}
