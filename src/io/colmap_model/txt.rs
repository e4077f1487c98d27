//! Text model files, written as COLMAP 3.8's `Write*Text` writes them: the same comment header,
//! numbers as a C++ stream prints them at precision 17 (`%.17g`), fields separated by one space.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Vector2, Vector3};

use super::{
    check_point, checked_camera, checked_pose, ordered, Image, ModelError, ModelErrorKind, Point2D,
    Point3D, SparseModel,
};
use crate::camera::{Camera, CameraModel};
use crate::geometry::qvec;
use crate::ids::{CameraId, ImageId, Point3DId};

/// `x` as C's `printf("%.17g", x)` (and a C++ stream at precision 17) prints it: 17 significant
/// digits, trailing zeros dropped, exponent form when the exponent is < −4 or ≥ 17.
pub fn format_g17(x: f64) -> String {
    const PRECISION: i32 = 17;
    if x.is_nan() {
        return if x.is_sign_negative() { "-nan" } else { "nan" }.into();
    }
    if x.is_infinite() {
        return if x < 0.0 { "-inf" } else { "inf" }.into();
    }
    if x == 0.0 {
        return if x.is_sign_negative() { "-0" } else { "0" }.into();
    }
    let sci = format!("{:.*e}", (PRECISION - 1) as usize, x);
    let (mantissa, exponent) = sci.split_once('e').unwrap_or((&sci, "0"));
    let exponent: i32 = exponent.parse().unwrap_or(0);
    fn trim(s: &str) -> &str {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.')
        } else {
            s
        }
    }
    if !(-4..PRECISION).contains(&exponent) {
        let sign = if exponent < 0 { '-' } else { '+' };
        format!("{}e{sign}{:02}", trim(mantissa), exponent.abs())
    } else {
        let fixed = format!("{:.*}", (PRECISION - 1 - exponent) as usize, x);
        trim(&fixed).to_string()
    }
}

/// COLMAP's `NormalizeQuaternion` as its text writer applies it, summing squares in the order
/// Eigen's SSE2 reduction of a `Vector4d` does: (w² + y²) + (x² + z²). On lund-mini this
/// changes no quaternion (the mapper's are unit to the last bit), so the fixture does not tell
/// this order from the naive one.
fn normalize_qvec(q: [f64; 4]) -> [f64; 4] {
    let norm = ((q[0] * q[0] + q[2] * q[2]) + (q[1] * q[1] + q[3] * q[3])).sqrt();
    if norm == 0.0 {
        [1.0, q[1], q[2], q[3]]
    } else {
        q.map(|v| v / norm)
    }
}

struct Lines<'a> {
    path: &'a Path,
    lines: std::iter::Enumerate<std::str::Lines<'a>>,
}

impl<'a> Lines<'a> {
    fn new(path: &'a Path, bytes: &'a [u8]) -> Result<Self, ModelError> {
        let text = std::str::from_utf8(bytes).map_err(|e| {
            ModelError::new(
                path,
                ModelErrorKind::Invalid(format!("not UTF-8 text: {e}")),
            )
        })?;
        Ok(Lines {
            path,
            lines: text.lines().enumerate(),
        })
    }

    /// The next line that is neither empty nor a comment, with its 1-based number.
    fn next_record(&mut self) -> Option<(usize, &'a str)> {
        self.lines
            .by_ref()
            .map(|(i, l)| (i + 1, l.trim()))
            .find(|(_, l)| !l.is_empty() && !l.starts_with('#'))
    }

    /// The line right after, whatever it holds (an image's keypoint line may be empty).
    fn next_raw(&mut self, after: usize) -> Result<(usize, &'a str), ModelError> {
        self.lines
            .next()
            .map(|(i, l)| (i + 1, l.trim()))
            .ok_or_else(|| {
                self.error(
                    after + 1,
                    "file ends before this image's keypoint line".into(),
                )
            })
    }

    fn error(&self, line: usize, what: String) -> ModelError {
        ModelError::new(self.path, ModelErrorKind::Parse { line, what })
    }
}

fn parse<T: std::str::FromStr>(
    lines: &Lines,
    line: usize,
    field: &str,
    what: &str,
) -> Result<T, ModelError> {
    field
        .parse()
        .map_err(|_| lines.error(line, format!("{what}: cannot parse {field:?}")))
}

fn fields_at_least<'a>(
    lines: &Lines,
    line: usize,
    text: &'a str,
    n: usize,
    what: &str,
) -> Result<Vec<&'a str>, ModelError> {
    let fields: Vec<&str> = text.split_whitespace().collect();
    if fields.len() < n {
        return Err(lines.error(
            line,
            format!("{what}: expected at least {n} fields, got {}", fields.len()),
        ));
    }
    Ok(fields)
}

pub(super) fn read_cameras(
    path: &Path,
    bytes: &[u8],
    model: &mut SparseModel,
) -> Result<(), ModelError> {
    let mut lines = Lines::new(path, bytes)?;
    while let Some((no, text)) = lines.next_record() {
        let f = fields_at_least(&lines, no, text, 4, "camera")?;
        let id = CameraId(parse(&lines, no, f[0], "CAMERA_ID")?);
        let camera_model =
            CameraModel::from_name(f[1]).map_err(|e| lines.error(no, e.to_string()))?;
        let width = parse(&lines, no, f[2], "WIDTH")?;
        let height = parse(&lines, no, f[3], "HEIGHT")?;
        let params = f[4..]
            .iter()
            .map(|p| parse(&lines, no, p, "PARAMS"))
            .collect::<Result<Vec<f64>, _>>()?;
        let camera = Camera::new(id, camera_model, width, height, params)
            .map_err(|e| lines.error(no, e.to_string()))?;
        let camera = checked_camera(camera).map_err(|what| lines.error(no, what))?;
        if model.cameras.insert(id, camera).is_some() {
            return Err(lines.error(no, format!("camera {id} appears twice")));
        }
        model.order.cameras.push(id);
    }
    Ok(())
}

pub(super) fn read_images(
    path: &Path,
    bytes: &[u8],
    model: &mut SparseModel,
) -> Result<(), ModelError> {
    let mut lines = Lines::new(path, bytes)?;
    while let Some((no, text)) = lines.next_record() {
        let f = fields_at_least(&lines, no, text, 10, "image")?;
        let id = ImageId(parse(&lines, no, f[0], "IMAGE_ID")?);
        let mut v = [0.0; 7];
        for (k, value) in v.iter_mut().enumerate() {
            *value = parse(&lines, no, f[1 + k], "QW QX QY QZ TX TY TZ")?;
        }
        let camera_id = CameraId(parse(&lines, no, f[8], "CAMERA_ID")?);
        let name = f[9..].join(" ");
        let (no2, points_line) = lines.next_raw(no)?;
        let p: Vec<&str> = points_line.split_whitespace().collect();
        if p.len() % 3 != 0 {
            return Err(lines.error(
                no2,
                format!("POINTS2D: {} fields is not a multiple of 3", p.len()),
            ));
        }
        let mut points2d = Vec::with_capacity(p.len() / 3);
        for chunk in p.chunks_exact(3) {
            let x = parse(&lines, no2, chunk[0], "X")?;
            let y = parse(&lines, no2, chunk[1], "Y")?;
            let point3d: i64 = parse(&lines, no2, chunk[2], "POINT3D_ID")?;
            let point3d_id = match point3d {
                -1 => None,
                id if id >= 0 => Some(Point3DId(id as u64)),
                id => return Err(lines.error(no2, format!("POINT3D_ID {id} is negative"))),
            };
            points2d.push(Point2D {
                xy: Vector2::new(x, y),
                point3d_id,
            });
        }
        let cam_from_world = checked_pose([v[0], v[1], v[2], v[3]], [v[4], v[5], v[6]])
            .map_err(|what| lines.error(no, format!("image {id} (name {name}): {what}")))?;
        let image = Image {
            id,
            camera_id,
            name,
            cam_from_world,
            points2d,
        };
        if model.images.insert(id, image).is_some() {
            return Err(lines.error(no, format!("image {id} appears twice")));
        }
        model.order.images.push(id);
    }
    Ok(())
}

pub(super) fn read_points(
    path: &Path,
    bytes: &[u8],
    model: &mut SparseModel,
) -> Result<(), ModelError> {
    let mut lines = Lines::new(path, bytes)?;
    while let Some((no, text)) = lines.next_record() {
        let f = fields_at_least(&lines, no, text, 8, "point")?;
        let id = Point3DId(parse(&lines, no, f[0], "POINT3D_ID")?);
        let xyz = Vector3::new(
            parse(&lines, no, f[1], "X")?,
            parse(&lines, no, f[2], "Y")?,
            parse(&lines, no, f[3], "Z")?,
        );
        check_point(id, &xyz).map_err(|what| lines.error(no, what))?;
        let rgb = [
            parse(&lines, no, f[4], "R")?,
            parse(&lines, no, f[5], "G")?,
            parse(&lines, no, f[6], "B")?,
        ];
        let error = parse(&lines, no, f[7], "ERROR")?;
        let t = &f[8..];
        if t.len() % 2 != 0 {
            return Err(lines.error(
                no,
                format!("TRACK: {} fields is not a multiple of 2", t.len()),
            ));
        }
        let track = t
            .chunks_exact(2)
            .map(|c| {
                Ok((
                    ImageId(parse(&lines, no, c[0], "IMAGE_ID")?),
                    parse(&lines, no, c[1], "POINT2D_IDX")?,
                ))
            })
            .collect::<Result<Vec<_>, ModelError>>()?;
        if model
            .points
            .insert(
                id,
                Point3D {
                    xyz,
                    rgb,
                    error,
                    track,
                },
            )
            .is_some()
        {
            return Err(lines.error(no, format!("point {id} appears twice")));
        }
        model.order.points.push(id);
    }
    Ok(())
}

/// Appends `values` as `%.17g`, each followed by one space.
fn push_numbers(line: &mut String, values: &[f64]) {
    for v in values {
        line.push_str(&format_g17(*v));
        line.push(' ');
    }
}

/// Ends a record line as COLMAP does: drop the last separator, add a newline.
fn end_line(out: &mut String, mut line: String) {
    if line.ends_with(' ') {
        line.pop();
    }
    out.push_str(&line);
    out.push('\n');
}

pub(super) fn write_cameras(model: &SparseModel) -> Vec<u8> {
    let mut out = String::new();
    out.push_str("# Camera list with one line of data per camera:\n");
    out.push_str("#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n");
    let _ = writeln!(out, "# Number of cameras: {}", model.cameras.len());
    for id in ordered(&model.cameras, &model.order.cameras) {
        let camera = &model.cameras[&id];
        let mut line = format!(
            "{} {} {} {} ",
            id,
            camera.model.name(),
            camera.width,
            camera.height
        );
        push_numbers(&mut line, &camera.params);
        end_line(&mut out, line);
    }
    out.into_bytes()
}

pub(super) fn write_images(model: &SparseModel) -> Vec<u8> {
    let mut out = String::new();
    out.push_str("# Image list with two lines of data per image:\n");
    out.push_str("#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n");
    out.push_str("#   POINTS2D[] as (X, Y, POINT3D_ID)\n");
    let _ = writeln!(
        out,
        "# Number of images: {}, mean observations per image: {}",
        model.images.len(),
        format_g17(model.mean_observations_per_image())
    );
    for id in ordered(&model.images, &model.order.images) {
        let image = &model.images[&id];
        let mut line = format!("{id} ");
        push_numbers(&mut line, &normalize_qvec(qvec(&image.cam_from_world)));
        push_numbers(
            &mut line,
            image.cam_from_world.translation.vector.as_slice(),
        );
        let _ = write!(line, "{} {}", image.camera_id, image.name);
        out.push_str(&line);
        out.push('\n');
        let mut line = String::new();
        for p in &image.points2d {
            push_numbers(&mut line, p.xy.as_slice());
            match p.point3d_id {
                Some(point) => {
                    let _ = write!(line, "{point} ");
                }
                None => line.push_str("-1 "),
            }
        }
        end_line(&mut out, line);
    }
    out.into_bytes()
}

pub(super) fn write_points(model: &SparseModel) -> Vec<u8> {
    let mut out = String::new();
    out.push_str("# 3D point list with one line of data per point:\n");
    out.push_str("#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n");
    let _ = writeln!(
        out,
        "# Number of points: {}, mean track length: {}",
        model.points.len(),
        format_g17(model.mean_track_length())
    );
    for id in ordered(&model.points, &model.order.points) {
        let point = &model.points[&id];
        let mut line = format!("{id} ");
        push_numbers(&mut line, point.xyz.as_slice());
        let _ = write!(line, "{} {} {} ", point.rgb[0], point.rgb[1], point.rgb[2]);
        push_numbers(&mut line, &[point.error]);
        for (image_id, idx) in &point.track {
            let _ = write!(line, "{image_id} {idx} ");
        }
        end_line(&mut out, line);
    }
    out.into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn g17_matches_printf() {
        // Values and strings as glibc printf("%.17g") prints them.
        // Strings as glibc printf("%.17g") prints the values they parse to.
        let cases = [
            "290.68073248449525",
            "256",
            "-8.7590331331182224e-05",
            "0.10000000000000001",
            "1e+17",
            "10000000000000000",
            "0.0001",
            "1.0000000000000001e-05",
            "-0",
            "109.91666666666667",
            "1.5000000000000001e+300",
        ];
        for s in cases {
            let x: f64 = s.parse().unwrap();
            assert_eq!(format_g17(x), s);
        }
        assert_eq!(format_g17(0.1), "0.10000000000000001");
        assert_eq!(format_g17(1e-5), "1.0000000000000001e-05");
    }
}
