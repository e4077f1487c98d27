//! Binary model files, little-endian, as COLMAP 3.8's `Write*Binary` lays them out.

use std::path::Path;

use nalgebra::{Vector2, Vector3};

use super::{
    check_point, checked_camera, checked_pose, ordered, Image, ModelError, ModelErrorKind, Point2D,
    Point3D, SparseModel,
};
use crate::camera::{Camera, CameraModel};
use crate::geometry::qvec;
use crate::ids::{CameraId, ImageId, Point3DId};

/// `kInvalidPoint3DId`: a keypoint that observes no 3D point.
const INVALID_POINT3D_ID: u64 = u64::MAX;

/// A bounds-checked little-endian cursor; running out gives [`ModelErrorKind::Truncated`].
struct Reader<'a> {
    path: &'a Path,
    bytes: &'a [u8],
    offset: usize,
}

impl<'a> Reader<'a> {
    fn new(path: &'a Path, bytes: &'a [u8]) -> Self {
        Reader {
            path,
            bytes,
            offset: 0,
        }
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], ModelError> {
        let remaining = self.bytes.len() - self.offset;
        if n > remaining {
            return Err(ModelError::new(
                self.path,
                ModelErrorKind::Truncated {
                    offset: self.offset,
                    needed: n - remaining,
                    len: self.bytes.len(),
                },
            ));
        }
        let slice = &self.bytes[self.offset..self.offset + n];
        self.offset += n;
        Ok(slice)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], ModelError> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N)?);
        Ok(out)
    }

    fn u8(&mut self) -> Result<u8, ModelError> {
        Ok(self.array::<1>()?[0])
    }
    fn u32(&mut self) -> Result<u32, ModelError> {
        Ok(u32::from_le_bytes(self.array()?))
    }
    fn i32(&mut self) -> Result<i32, ModelError> {
        Ok(i32::from_le_bytes(self.array()?))
    }
    fn u64(&mut self) -> Result<u64, ModelError> {
        Ok(u64::from_le_bytes(self.array()?))
    }
    fn f64(&mut self) -> Result<f64, ModelError> {
        Ok(f64::from_le_bytes(self.array()?))
    }
    fn f64s<const N: usize>(&mut self) -> Result<[f64; N], ModelError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }

    /// A record count, checked against the bytes left so garbage cannot ask for a huge buffer.
    fn count(&mut self, min_record_bytes: usize) -> Result<usize, ModelError> {
        let at = self.offset;
        let n = self.u64()?;
        let remaining = (self.bytes.len() - self.offset) as u64;
        if n.saturating_mul(min_record_bytes as u64) > remaining {
            return Err(ModelError::new(
                self.path,
                ModelErrorKind::Truncated {
                    offset: at,
                    needed: (n.saturating_mul(min_record_bytes as u64) - remaining)
                        .try_into()
                        .unwrap_or(usize::MAX),
                    len: self.bytes.len(),
                },
            ));
        }
        Ok(n as usize)
    }

    fn invalid(&self, what: String) -> ModelError {
        ModelError::new(
            self.path,
            ModelErrorKind::Invalid(format!("at offset {}: {what}", self.offset)),
        )
    }

    /// A record whose bytes parsed but whose values are unusable: the message names the
    /// element, which says more than the offset.
    fn element(&self, what: String) -> ModelError {
        ModelError::new(self.path, ModelErrorKind::Invalid(what))
    }

    fn finish(&self) -> Result<(), ModelError> {
        let left = self.bytes.len() - self.offset;
        if left > 0 {
            return Err(ModelError::new(
                self.path,
                ModelErrorKind::TrailingBytes(left),
            ));
        }
        Ok(())
    }
}

pub(super) fn read_cameras(
    path: &Path,
    bytes: &[u8],
    model: &mut SparseModel,
) -> Result<(), ModelError> {
    let mut r = Reader::new(path, bytes);
    let n = r.count(4 + 4 + 8 + 8)?;
    for _ in 0..n {
        let id = CameraId(r.u32()?);
        let model_id = r.i32()?;
        let camera_model = CameraModel::from_id(model_id.into())
            .map_err(|e| r.invalid(format!("camera {id}: {e}")))?;
        let width = r.u64()?;
        let height = r.u64()?;
        let params = (0..camera_model.num_params())
            .map(|_| r.f64())
            .collect::<Result<Vec<_>, _>>()?;
        let camera = Camera::new(id, camera_model, width, height, params)
            .map_err(|e| r.invalid(format!("camera {id}: {e}")))?;
        let camera = checked_camera(camera).map_err(|what| r.element(what))?;
        if model.cameras.insert(id, camera).is_some() {
            return Err(r.invalid(format!("camera {id} appears twice")));
        }
        model.order.cameras.push(id);
    }
    r.finish()
}

pub(super) fn read_images(
    path: &Path,
    bytes: &[u8],
    model: &mut SparseModel,
) -> Result<(), ModelError> {
    let mut r = Reader::new(path, bytes);
    let n = r.count(4 + 7 * 8 + 4 + 1 + 8)?;
    for _ in 0..n {
        let id = ImageId(r.u32()?);
        let qvec = r.f64s::<4>()?;
        let tvec = r.f64s::<3>()?;
        let camera_id = CameraId(r.u32()?);
        let rest = &r.bytes[r.offset..];
        let Some(len) = rest.iter().position(|&b| b == 0) else {
            return Err(r.invalid(format!("image {id}: name has no terminating NUL")));
        };
        let name = String::from_utf8(rest[..len].to_vec())
            .map_err(|_| r.invalid(format!("image {id}: name is not UTF-8")))?;
        r.take(len + 1)?;
        let n2d = r.count(24)?;
        let mut points2d = Vec::with_capacity(n2d);
        for _ in 0..n2d {
            let [x, y] = r.f64s::<2>()?;
            let point3d = r.u64()?;
            points2d.push(Point2D {
                xy: Vector2::new(x, y),
                point3d_id: (point3d != INVALID_POINT3D_ID).then_some(Point3DId(point3d)),
            });
        }
        let cam_from_world = checked_pose(qvec, tvec)
            .map_err(|what| r.element(format!("image {id} (name {name}): {what}")))?;
        let image = Image {
            id,
            camera_id,
            name,
            cam_from_world,
            points2d,
        };
        if model.images.insert(id, image).is_some() {
            return Err(r.invalid(format!("image {id} appears twice")));
        }
        model.order.images.push(id);
    }
    r.finish()
}

pub(super) fn read_points(
    path: &Path,
    bytes: &[u8],
    model: &mut SparseModel,
) -> Result<(), ModelError> {
    let mut r = Reader::new(path, bytes);
    let n = r.count(8 + 24 + 3 + 8 + 8)?;
    for _ in 0..n {
        let id = Point3DId(r.u64()?);
        let xyz = r.f64s::<3>()?;
        let rgb = [r.u8()?, r.u8()?, r.u8()?];
        let error = r.f64()?;
        let len = r.count(8)?;
        let mut track = Vec::with_capacity(len);
        for _ in 0..len {
            track.push((ImageId(r.u32()?), r.u32()?));
        }
        let xyz = Vector3::from(xyz);
        check_point(id, &xyz).map_err(|what| r.element(what))?;
        let point = Point3D {
            xyz,
            rgb,
            error,
            track,
        };
        if model.points.insert(id, point).is_some() {
            return Err(r.invalid(format!("point {id} appears twice")));
        }
        model.order.points.push(id);
    }
    r.finish()
}

fn put_f64s(out: &mut Vec<u8>, values: &[f64]) {
    for v in values {
        out.extend(v.to_le_bytes());
    }
}

pub(super) fn write_cameras(model: &SparseModel) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend((model.cameras.len() as u64).to_le_bytes());
    for id in ordered(&model.cameras, &model.order.cameras) {
        let camera = &model.cameras[&id];
        out.extend(id.0.to_le_bytes());
        out.extend(camera.model.id().to_le_bytes());
        out.extend(camera.width.to_le_bytes());
        out.extend(camera.height.to_le_bytes());
        put_f64s(&mut out, &camera.params);
    }
    out
}

pub(super) fn write_images(model: &SparseModel) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend((model.images.len() as u64).to_le_bytes());
    for id in ordered(&model.images, &model.order.images) {
        let image = &model.images[&id];
        out.extend(id.0.to_le_bytes());
        put_f64s(&mut out, &qvec(&image.cam_from_world));
        put_f64s(&mut out, image.cam_from_world.translation.vector.as_slice());
        out.extend(image.camera_id.0.to_le_bytes());
        out.extend(image.name.as_bytes());
        out.push(0);
        out.extend((image.points2d.len() as u64).to_le_bytes());
        for p in &image.points2d {
            put_f64s(&mut out, p.xy.as_slice());
            let point3d = p.point3d_id.map_or(INVALID_POINT3D_ID, |id| id.0);
            out.extend(point3d.to_le_bytes());
        }
    }
    out
}

pub(super) fn write_points(model: &SparseModel) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend((model.points.len() as u64).to_le_bytes());
    for id in ordered(&model.points, &model.order.points) {
        let point = &model.points[&id];
        out.extend(id.0.to_le_bytes());
        put_f64s(&mut out, point.xyz.as_slice());
        out.extend(point.rgb);
        out.extend(point.error.to_le_bytes());
        out.extend((point.track.len() as u64).to_le_bytes());
        for (image_id, idx) in &point.track {
            out.extend(image_id.0.to_le_bytes());
            out.extend(idx.to_le_bytes());
        }
    }
    out
}
