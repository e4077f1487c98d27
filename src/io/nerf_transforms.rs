//! NeRF synthetic `transforms*.json` as ground-truth poses: `frames[].transform_matrix` is a 4×4
//! camera-to-world in OpenGL camera axes (x right, y up, z backward); we return COLMAP's
//! `cam_from_world` in OpenCV axes (x right, y down, z forward), keyed by image file name.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde_json::Value;

#[derive(Debug, thiserror::Error)]
pub enum NerfError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: not JSON: {source}", path.display())]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error("{}: {what}", path.display())]
    Format { path: PathBuf, what: String },
}

/// Largest deviation of the bottom row from (0, 0, 0, 1) and of the rotation block from
/// orthonormality that we accept: the files store f32 (≈ 1e-7 relative), so 1e-3 only rejects
/// matrices that are not rigid at all (scaled, sheared, projective).
const RIGID_TOLERANCE: f64 = 1e-3;

/// The nearest rotation to `m` (Frobenius), via SVD, or `None` for a reflection or a degenerate
/// matrix.
fn nearest_rotation(m: &Matrix3<f64>) -> Option<Rotation3<f64>> {
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let r = u * v_t;
    if r.determinant() <= 0.0 {
        return None;
    }
    Some(Rotation3::from_matrix_unchecked(r))
}

/// `cam_from_world` (OpenCV axes) from a NeRF camera-to-world (OpenGL axes).
pub fn cam_from_world_from_nerf(
    camera_to_world_gl: &Matrix4<f64>,
) -> Result<Isometry3<f64>, String> {
    if camera_to_world_gl.iter().any(|x| !x.is_finite()) {
        return Err("matrix has a non-finite entry".into());
    }
    let bottom = camera_to_world_gl.fixed_view::<1, 4>(3, 0);
    let expected = nalgebra::RowVector4::new(0.0, 0.0, 0.0, 1.0);
    if (bottom - expected).abs().max() > RIGID_TOLERANCE {
        return Err(format!("bottom row is {bottom}, not (0 0 0 1)"));
    }
    // Flipping the camera's y and z axes turns OpenGL camera axes into OpenCV ones.
    let flip = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
    let world_from_cam_cv = camera_to_world_gl.fixed_view::<3, 3>(0, 0) * flip;
    let gram = world_from_cam_cv.transpose() * world_from_cam_cv;
    if (gram - Matrix3::identity()).abs().max() > RIGID_TOLERANCE {
        return Err("rotation block is not orthonormal (scaled or sheared)".into());
    }
    let rotation = nearest_rotation(&world_from_cam_cv)
        .ok_or("rotation block is a reflection, not a rotation")?;
    let centre: Vector3<f64> = camera_to_world_gl.fixed_view::<3, 1>(0, 3).into();
    let world_from_cam = Isometry3::from_parts(
        Translation3::from(centre),
        UnitQuaternion::from_rotation_matrix(&rotation),
    );
    Ok(world_from_cam.inverse())
}

/// The image name of a frame: the last component of `file_path`, with `.png` added when it has
/// no extension (the synthetic scenes' convention, "./train/r_0" → "r_0.png").
fn image_name(file_path: &str) -> String {
    let last = file_path.rsplit(['/', '\\']).next().unwrap_or(file_path);
    if Path::new(last).extension().is_some() {
        last.to_string()
    } else {
        format!("{last}.png")
    }
}

fn matrix4(value: &Value) -> Result<Matrix4<f64>, String> {
    let rows = value
        .as_array()
        .filter(|r| r.len() == 4)
        .ok_or("transform_matrix is not an array of 4 rows")?;
    let mut m = Matrix4::zeros();
    for (i, row) in rows.iter().enumerate() {
        let row = row
            .as_array()
            .filter(|r| r.len() == 4)
            .ok_or_else(|| format!("transform_matrix row {i} is not an array of 4 numbers"))?;
        for (j, x) in row.iter().enumerate() {
            m[(i, j)] = x
                .as_f64()
                .ok_or_else(|| format!("transform_matrix[{i}][{j}] is not a number"))?;
        }
    }
    Ok(m)
}

/// Reads `path` into (image name, `cam_from_world` in OpenCV axes), in file order.
pub fn read_nerf_transforms(
    path: impl AsRef<Path>,
) -> Result<Vec<(String, Isometry3<f64>)>, NerfError> {
    let path = path.as_ref();
    let text = crate::io::check_input_file(path)
        .and_then(|()| std::fs::read_to_string(path))
        .map_err(|source| NerfError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    parse_nerf_transforms(&text).map_err(|e| match e {
        ParseError::Json(source) => NerfError::Json {
            path: path.to_path_buf(),
            source,
        },
        ParseError::Format(what) => NerfError::Format {
            path: path.to_path_buf(),
            what,
        },
    })
}

enum ParseError {
    Json(serde_json::Error),
    Format(String),
}

fn parse_nerf_transforms(text: &str) -> Result<Vec<(String, Isometry3<f64>)>, ParseError> {
    let root: Value = serde_json::from_str(text).map_err(ParseError::Json)?;
    let format = |what: String| ParseError::Format(what);
    match root.get("camera_angle_x").map(Value::as_f64) {
        None => return Err(format("missing key camera_angle_x".into())),
        Some(Some(a)) if a.is_finite() && a > 0.0 && a < std::f64::consts::PI => {}
        Some(_) => return Err(format("camera_angle_x is not an angle in (0, π)".into())),
    }
    let frames = root
        .get("frames")
        .ok_or_else(|| format("missing key frames".into()))?
        .as_array()
        .ok_or_else(|| format("frames is not an array".into()))?;
    if frames.is_empty() {
        return Err(format("frames is empty".into()));
    }
    let mut poses = Vec::with_capacity(frames.len());
    let mut names = std::collections::BTreeSet::new();
    for (k, frame) in frames.iter().enumerate() {
        let file_path = frame
            .get("file_path")
            .and_then(Value::as_str)
            .ok_or_else(|| format(format!("frames[{k}]: missing string key file_path")))?;
        let matrix = frame.get("transform_matrix").ok_or_else(|| {
            format(format!(
                "frames[{k}] ({file_path}): missing key transform_matrix"
            ))
        })?;
        let cam_from_world = matrix4(matrix)
            .and_then(|m| cam_from_world_from_nerf(&m))
            .map_err(|what| format(format!("frames[{k}] ({file_path}): {what}")))?;
        let name = image_name(file_path);
        if !names.insert(name.clone()) {
            return Err(format(format!("frames[{k}]: image {name} appears twice")));
        }
        poses.push((name, cam_from_world));
    }
    Ok(poses)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    /// Camera at (0, 0, 4) looking at the origin, up = world +y, in NeRF's OpenGL convention:
    /// the camera's z axis points backward (+z world), y up, x right.
    const ONE_FRAME: &str = r#"{"camera_angle_x": 0.69, "frames": [{"file_path": "./train/r_0",
        "transform_matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,4],[0,0,0,1]]}]}"#;

    #[test]
    fn opengl_camera_becomes_opencv_cam_from_world() {
        let poses = match parse_nerf_transforms(ONE_FRAME) {
            Ok(p) => p,
            Err(_) => panic!("parse failed"),
        };
        assert_eq!(poses.len(), 1);
        assert_eq!(poses[0].0, "r_0.png");
        let cam_from_world = poses[0].1;
        let world_from_cam = cam_from_world.inverse();
        // Centre at (0, 0, 4).
        let centre = world_from_cam * Point3::origin();
        assert!((centre - Point3::new(0.0, 0.0, 4.0)).norm() < 1e-12);
        // OpenCV +z (forward) points at the origin: world direction (0, 0, −1).
        let forward = world_from_cam * Vector3::z();
        assert!(
            (forward - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12,
            "{forward}"
        );
        // OpenCV +y is image down: world −y.
        let down = world_from_cam * Vector3::y();
        assert!(
            (down - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12,
            "{down}"
        );
        // The origin projects to the principal point, 4 units in front.
        let origin_in_cam = cam_from_world * Point3::origin();
        assert!((origin_in_cam - Point3::new(0.0, 0.0, 4.0)).norm() < 1e-12);
    }

    #[test]
    fn a_float32_rotation_is_reorthonormalized() {
        let exact = Rotation3::from_euler_angles(0.3, -0.7, 1.1);
        let mut m = Matrix4::identity();
        for i in 0..3 {
            for j in 0..3 {
                m[(i, j)] = exact[(i, j)] as f32 as f64;
            }
        }
        let pose = cam_from_world_from_nerf(&m).unwrap();
        let r = pose.rotation.to_rotation_matrix().into_inner();
        assert!((r.transpose() * r - Matrix3::identity()).abs().max() < 1e-14);
    }

    #[test]
    fn bad_frames_are_named() {
        let cases = [
            (r#"{"frames": []}"#, "camera_angle_x"),
            (r#"{"camera_angle_x": 0.7}"#, "missing key frames"),
            (
                r#"{"camera_angle_x": 0.7, "frames": [{"file_path": "a"}]}"#,
                "frames[0] (a): missing key transform_matrix",
            ),
            (
                r#"{"camera_angle_x": 0.7, "frames": [{"file_path": "a",
                   "transform_matrix": [[1,0,0],[0,1,0],[0,0,1]]}]}"#,
                "array of 4 rows",
            ),
            (
                r#"{"camera_angle_x": 0.7, "frames": [{"file_path": "a",
                   "transform_matrix": [[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]}"#,
                "not orthonormal",
            ),
            (
                r#"{"camera_angle_x": 0.7, "frames": [{"file_path": "a",
                   "transform_matrix": [[-1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]}"#,
                "reflection",
            ),
            (
                r#"{"camera_angle_x": 0.7, "frames": [{"file_path": "a",
                   "transform_matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,1,1]]}]}"#,
                "bottom row",
            ),
        ];
        for (text, expected) in cases {
            match parse_nerf_transforms(text) {
                Err(ParseError::Format(what)) => {
                    assert!(what.contains(expected), "{what:?} lacks {expected:?}")
                }
                Err(ParseError::Json(e)) => panic!("{text}: JSON error {e}"),
                Ok(_) => panic!("{text}: accepted"),
            }
        }
        // NaN is not JSON; serde_json rejects it, and read_nerf_transforms names the file.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("transforms_nan.json");
        std::fs::write(&path, ONE_FRAME.replace("[1,0,0,0]", "[NaN,0,0,0]")).unwrap();
        let message = read_nerf_transforms(&path).unwrap_err().to_string();
        assert!(message.contains("transforms_nan.json"), "{message}");
        assert!(cam_from_world_from_nerf(&Matrix4::from_element(f64::NAN))
            .unwrap_err()
            .contains("non-finite"));
    }

    #[test]
    fn names_get_png_when_they_have_no_extension() {
        assert_eq!(image_name("./train/r_12"), "r_12.png");
        assert_eq!(image_name("images/a.jpg"), "a.jpg");
        assert_eq!(image_name("r_3"), "r_3.png");
    }
}
