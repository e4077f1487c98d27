//! Training checkpoints: everything needed to resume bit for bit (step, every parameter group
//! with its Adam state, poses, track points, the RNG position, every option of the run).
//!
//! # Format (version 2, little-endian)
//! ```text
//! magic    8 bytes  "GLOMCKPT"
//! version  u32      2
//! hlen     u64      length of the header
//! header   hlen     JSON (`Header`): step, the run's options (JSON), SH degree, the parameter
//!                   groups (name, stride s_g), counts N (Gaussians), I (images), P (track
//!                   points), Adam step counters, image ids, frozen flags, RNG state
//! arrays, in this order, lengths from the counts:
//!   groups         f32: each group's values, s_g·N each, in the header's order
//!   group Adam m   f32: the same arrays
//!   group Adam v   f32: the same arrays
//!   poses          f64: 7I (qw qx qy qz tx ty tz, the quaternion exactly as held)
//!   pose Adam      f64: m 6I, v 6I
//!   point ids      u64: P
//!   track points   f64: 3P
//!   point Adam     f64: m 3P, v 3P
//! ```
//! Floats are stored by their bits, so a reload is bit-identical (NaN payloads included). The
//! file is written atomically ([`crate::io::write_atomic`]), so a crash mid-write leaves the
//! previous checkpoint; the reader checks magic, version, header and every length, and names the
//! section where a file ends early. There is no checksum: atomic writes rule out torn files, and
//! hashing gigabytes at every save was not worth it.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::pose_update::{AdamParams, VecAdam};
use crate::ids::{ImageId, Point3DId};

/// First bytes of every checkpoint.
pub const CHECKPOINT_MAGIC: [u8; 8] = *b"GLOMCKPT";
/// The format version this code writes and reads.
pub const CHECKPOINT_VERSION: u32 = 2;

/// A checkpoint error, naming the file.
#[derive(Debug, thiserror::Error)]
#[error("{}: {kind}", path.display())]
pub struct CheckpointError {
    pub path: PathBuf,
    pub kind: CheckpointErrorKind,
}

#[derive(Debug, thiserror::Error)]
pub enum CheckpointErrorKind {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("not a glomesh checkpoint (magic bytes {0:?})")]
    BadMagic(Vec<u8>),
    #[error("checkpoint format version {found}; this build reads version {supported}")]
    Version { found: u32, supported: u32 },
    #[error("truncated in {section}: needs {needed} bytes at offset {offset}, the file has {len}")]
    Truncated {
        section: &'static str,
        offset: usize,
        needed: usize,
        len: usize,
    },
    #[error("{0} unexpected bytes after the last array")]
    TrailingBytes(usize),
    #[error("header: {0}")]
    Header(String),
    #[error("inconsistent checkpoint: {0}")]
    Inconsistent(String),
    #[error(
        "written with {option} = {found}, this run has {option} = {expected}; resume with the \
         checkpoint's value or start a new run directory"
    )]
    OptionChanged {
        option: String,
        found: String,
        expected: String,
    },
    #[error(
        "its parameter groups are {found}, this run's are {expected}; start a new run directory"
    )]
    GroupsDiffer { found: String, expected: String },
}

/// The position of a `ChaCha8Rng` stream: restoring it continues the same numbers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RngState {
    pub seed: [u8; 32],
    pub stream: u64,
    /// Words (u32) consumed since the stream start.
    pub word_pos: u128,
}

impl RngState {
    pub fn capture(rng: &ChaCha8Rng) -> Self {
        Self {
            seed: rng.get_seed(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos(),
        }
    }

    pub fn restore(&self) -> ChaCha8Rng {
        use rand::SeedableRng;
        let mut rng = ChaCha8Rng::from_seed(self.seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(self.word_pos);
        rng
    }
}

/// One parameter group's values and Adam moments ([`super::params`]; SH DC and rest share the
/// `sh` group: their rates differ, not their moments' layout).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GroupState {
    pub name: String,
    /// f32 per Gaussian.
    pub stride: usize,
    pub values: Vec<f32>,
    pub m: Vec<f32>,
    pub v: Vec<f32>,
}

/// Moments and step of a [`VecAdam`] (its hyper-parameters live in the options).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VecAdamState<const N: usize> {
    pub step: u64,
    pub m: Vec<[f64; N]>,
    pub v: Vec<[f64; N]>,
}

impl<const N: usize> VecAdamState<N> {
    pub fn capture(adam: &VecAdam<N>) -> Self {
        Self {
            step: adam.step,
            m: adam.m.clone(),
            v: adam.v.clone(),
        }
    }

    pub fn restore(&self, params: AdamParams) -> VecAdam<N> {
        VecAdam {
            params,
            step: self.step,
            m: self.m.clone(),
            v: self.v.clone(),
        }
    }
}

/// Everything a training run needs to resume.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// Optimizer steps taken.
    pub step: u64,
    /// Every option of the run that wrote it (JSON), so that a resume can name a changed one.
    pub options: serde_json::Value,
    pub sh_degree: u32,
    /// Every parameter group, in the run's table order.
    pub groups: Vec<GroupState>,
    /// The step count of the groups' Adam (bias corrections).
    pub groups_adam_step: u64,
    /// Image `j`'s id; poses, pose moments and frozen flags follow this order.
    pub image_ids: Vec<ImageId>,
    pub cam_from_world: Vec<Isometry3<f64>>,
    pub pose_adam: VecAdamState<6>,
    pub pose_frozen: Vec<bool>,
    /// Track point `k`'s id; points and their moments follow this order.
    pub point_ids: Vec<Point3DId>,
    pub points_world: Vec<Vector3<f64>>,
    pub point_adam: VecAdamState<3>,
    pub rng: RngState,
}

#[derive(Serialize, Deserialize)]
struct Header {
    step: u64,
    options: serde_json::Value,
    sh_degree: u32,
    /// `(name, stride)` of each group.
    groups: Vec<(String, u64)>,
    num_gaussians: u64,
    num_images: u64,
    num_points: u64,
    groups_adam_step: u64,
    pose_adam_step: u64,
    point_adam_step: u64,
    image_ids: Vec<u32>,
    pose_frozen: Vec<bool>,
    rng_seed: Vec<u8>,
    rng_stream: u64,
    /// u128 as a decimal string (JSON numbers stop at 2⁶⁴ in most readers).
    rng_word_pos: String,
}

impl Checkpoint {
    /// Values a resume could not use: an SH degree above 3, a step beyond the trainer's u32,
    /// a non-finite parameter or moment, a pose quaternion off the unit sphere.
    fn check_values(&self) -> Result<(), CheckpointErrorKind> {
        let bad = |what: String| Err(CheckpointErrorKind::Inconsistent(what));
        if self.sh_degree > 3 {
            return bad(format!("SH degree {} (at most 3)", self.sh_degree));
        }
        for (what, step) in [
            ("step", self.step),
            ("group Adam step", self.groups_adam_step),
        ] {
            if step > u64::from(u32::MAX) {
                return bad(format!("{what} {step} is beyond 2^32 − 1"));
            }
        }
        for g in &self.groups {
            for (label, values) in [("values", &g.values), ("Adam m", &g.m), ("Adam v", &g.v)] {
                if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                    return bad(format!("group {} {label}[{i}] is {}", g.name, values[i]));
                }
            }
        }
        for (j, pose) in self.cam_from_world.iter().enumerate() {
            let norm = pose.rotation.quaternion().norm();
            let finite = pose.translation.vector.iter().all(|v| v.is_finite());
            if !(norm - 1.0).abs().lt(&1e-6) || !finite {
                return bad(format!(
                    "pose {j}: quaternion of norm {norm} or a non-finite translation"
                ));
            }
        }
        Ok(())
    }

    /// The Gaussian count (from the first group).
    pub fn num_gaussians(&self) -> usize {
        match self.groups.first() {
            Some(g) if g.stride > 0 => g.values.len() / g.stride,
            _ => 0,
        }
    }

    /// Checks that every array length agrees with the counts.
    pub fn validate(&self) -> Result<(), CheckpointErrorKind> {
        let n = self.num_gaussians();
        let bad = |what: String| Err(CheckpointErrorKind::Inconsistent(what));
        if self.groups.is_empty() {
            return bad("no parameter groups".to_string());
        }
        for g in &self.groups {
            for (label, values) in [("values", &g.values), ("Adam m", &g.m), ("Adam v", &g.v)] {
                if values.len() != n * g.stride {
                    return bad(format!(
                        "group {} {label} has {} f32, {n} Gaussians need {}",
                        g.name,
                        values.len(),
                        n * g.stride
                    ));
                }
            }
        }
        let i = self.image_ids.len();
        for (what, len) in [
            ("poses", self.cam_from_world.len()),
            ("pose Adam m", self.pose_adam.m.len()),
            ("pose Adam v", self.pose_adam.v.len()),
            ("pose frozen flags", self.pose_frozen.len()),
        ] {
            if len != i {
                return bad(format!("{what}: {len} entries for {i} images"));
            }
        }
        let p = self.point_ids.len();
        for (what, len) in [
            ("track points", self.points_world.len()),
            ("point Adam m", self.point_adam.m.len()),
            ("point Adam v", self.point_adam.v.len()),
        ] {
            if len != p {
                return bad(format!("{what}: {len} entries for {p} point ids"));
            }
        }
        Ok(())
    }

    /// The file's bytes (format in the module docs).
    pub fn to_bytes(&self) -> Result<Vec<u8>, CheckpointErrorKind> {
        self.validate()?;
        let header = Header {
            step: self.step,
            options: self.options.clone(),
            sh_degree: self.sh_degree,
            groups: self
                .groups
                .iter()
                .map(|g| (g.name.clone(), g.stride as u64))
                .collect(),
            num_gaussians: self.num_gaussians() as u64,
            num_images: self.image_ids.len() as u64,
            num_points: self.point_ids.len() as u64,
            groups_adam_step: self.groups_adam_step,
            pose_adam_step: self.pose_adam.step,
            point_adam_step: self.point_adam.step,
            image_ids: self.image_ids.iter().map(|id| id.0).collect(),
            pose_frozen: self.pose_frozen.clone(),
            rng_seed: self.rng.seed.to_vec(),
            rng_stream: self.rng.stream,
            rng_word_pos: self.rng.word_pos.to_string(),
        };
        let header =
            serde_json::to_vec(&header).map_err(|e| CheckpointErrorKind::Header(e.to_string()))?;
        let n = self.num_gaussians();
        let (i, p) = (self.image_ids.len(), self.point_ids.len());
        let strides: usize = self.groups.iter().map(|g| g.stride).sum();
        let array_bytes = 4 * 3 * strides * n + 8 * (19 * i + 10 * p);
        let mut out = Vec::with_capacity(20 + header.len() + array_bytes);
        out.extend_from_slice(&CHECKPOINT_MAGIC);
        out.extend_from_slice(&CHECKPOINT_VERSION.to_le_bytes());
        out.extend_from_slice(&(header.len() as u64).to_le_bytes());
        out.extend_from_slice(&header);
        for part in 0..3 {
            for g in &self.groups {
                extend_f32_le(&mut out, [&g.values, &g.m, &g.v][part]);
            }
        }
        let mut f64s = |values: &mut dyn Iterator<Item = f64>| {
            values.for_each(|v| out.extend_from_slice(&v.to_le_bytes()))
        };
        f64s(&mut self.cam_from_world.iter().flat_map(|pose| {
            let q = pose.rotation.quaternion();
            let t = pose.translation.vector;
            [q.w, q.i, q.j, q.k, t.x, t.y, t.z]
        }));
        f64s(&mut self.pose_adam.m.iter().flatten().copied());
        f64s(&mut self.pose_adam.v.iter().flatten().copied());
        self.point_ids
            .iter()
            .for_each(|id| out.extend_from_slice(&id.0.to_le_bytes()));
        let mut f64s = |values: &mut dyn Iterator<Item = f64>| {
            values.for_each(|v| out.extend_from_slice(&v.to_le_bytes()))
        };
        f64s(&mut self.points_world.iter().flat_map(|x| [x.x, x.y, x.z]));
        f64s(&mut self.point_adam.m.iter().flatten().copied());
        f64s(&mut self.point_adam.v.iter().flatten().copied());
        Ok(out)
    }

    /// Parses the bytes of a checkpoint file.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, CheckpointErrorKind> {
        let mut r = Reader { bytes, offset: 0 };
        let header = read_header(&mut r)?;
        let (n, i, p) = header.counts()?;
        let rng = header.rng_state()?;
        let groups = read_groups(&mut r, &header.groups, n)?;
        let poses = r.f64_rows::<7>("poses", i)?;
        let pose_m = r.f64_rows("pose Adam first moments", i)?;
        let pose_v = r.f64_rows("pose Adam second moments", i)?;
        let point_ids = r.u64s("point ids", p)?;
        let points = r.f64_rows::<3>("track points", p)?;
        let point_m = r.f64_rows("point Adam first moments", p)?;
        let point_v = r.f64_rows("point Adam second moments", p)?;
        if r.offset != bytes.len() {
            return Err(CheckpointErrorKind::TrailingBytes(bytes.len() - r.offset));
        }
        let checkpoint = Checkpoint {
            step: header.step,
            options: header.options,
            sh_degree: header.sh_degree,
            groups,
            groups_adam_step: header.groups_adam_step,
            image_ids: header.image_ids.iter().map(|&id| ImageId(id)).collect(),
            cam_from_world: poses
                .iter()
                .map(|c| {
                    let rotation =
                        UnitQuaternion::new_unchecked(Quaternion::new(c[0], c[1], c[2], c[3]));
                    Isometry3::from_parts(Translation3::new(c[4], c[5], c[6]), rotation)
                })
                .collect(),
            pose_adam: VecAdamState {
                step: header.pose_adam_step,
                m: pose_m,
                v: pose_v,
            },
            pose_frozen: header.pose_frozen,
            point_ids: point_ids.into_iter().map(Point3DId).collect(),
            points_world: points.iter().map(|&c| Vector3::from(c)).collect(),
            point_adam: VecAdamState {
                step: header.point_adam_step,
                m: point_m,
                v: point_v,
            },
            rng,
        };
        checkpoint.validate()?;
        checkpoint.check_values()?;
        Ok(checkpoint)
    }
}

/// Magic, version and the JSON header: everything before the arrays.
fn read_header(r: &mut Reader) -> Result<Header, CheckpointErrorKind> {
    let magic = r.take("magic", 8)?;
    if magic != CHECKPOINT_MAGIC {
        return Err(CheckpointErrorKind::BadMagic(magic.to_vec()));
    }
    let version = u32::from_le_bytes(r.array("version")?);
    if version != CHECKPOINT_VERSION {
        return Err(CheckpointErrorKind::Version {
            found: version,
            supported: CHECKPOINT_VERSION,
        });
    }
    let header_len = u64::from_le_bytes(r.array("header length")?);
    let header_len = usize::try_from(header_len)
        .map_err(|_| CheckpointErrorKind::Header(format!("length {header_len}")))?;
    serde_json::from_slice(r.take("header", header_len)?)
        .map_err(|e| CheckpointErrorKind::Header(e.to_string()))
}

/// A header count as a length on this host (a 64-bit file may not fit a 32-bit `usize`).
fn header_count(what: &str, v: u64) -> Result<usize, CheckpointErrorKind> {
    usize::try_from(v)
        .map_err(|_| CheckpointErrorKind::Header(format!("{what} count {v} is too large")))
}

/// The groups named in the header, with their values and moments: all groups' values first,
/// then all first moments, then all second moments (the file's order).
fn read_groups(
    r: &mut Reader,
    names_strides: &[(String, u64)],
    n: usize,
) -> Result<Vec<GroupState>, CheckpointErrorKind> {
    let mut groups: Vec<GroupState> = Vec::with_capacity(names_strides.len());
    for (name, stride) in names_strides {
        let stride = header_count("group stride", *stride)?;
        groups.push(GroupState {
            name: name.clone(),
            stride,
            ..Default::default()
        });
    }
    for (label, part) in [
        ("group values", 0),
        ("group Adam first moments", 1),
        ("group Adam second moments", 2),
    ] {
        for g in &mut groups {
            let values = r.f32s(label, n.saturating_mul(g.stride))?;
            *[&mut g.values, &mut g.m, &mut g.v][part] = values;
        }
    }
    Ok(groups)
}

impl Header {
    /// `(N, I, P)`: Gaussians, images, track points; the per-image header lists must match I.
    fn counts(&self) -> Result<(usize, usize, usize), CheckpointErrorKind> {
        let n = header_count("Gaussian", self.num_gaussians)?;
        let i = header_count("image", self.num_images)?;
        let p = header_count("point", self.num_points)?;
        if self.image_ids.len() != i || self.pose_frozen.len() != i {
            return Err(CheckpointErrorKind::Header(format!(
                "{} image ids and {} frozen flags for {i} images",
                self.image_ids.len(),
                self.pose_frozen.len()
            )));
        }
        Ok((n, i, p))
    }

    fn rng_state(&self) -> Result<RngState, CheckpointErrorKind> {
        let seed: [u8; 32] = self.rng_seed.as_slice().try_into().map_err(|_| {
            CheckpointErrorKind::Header(format!(
                "RNG seed has {} bytes, not 32",
                self.rng_seed.len()
            ))
        })?;
        let word_pos: u128 = self.rng_word_pos.parse().map_err(|_| {
            CheckpointErrorKind::Header(format!("RNG word position {:?}", self.rng_word_pos))
        })?;
        Ok(RngState {
            seed,
            stream: self.rng_stream,
            word_pos,
        })
    }
}

/// Appends `values` little-endian (one copy on little-endian hosts).
fn extend_f32_le(out: &mut Vec<u8>, values: &[f32]) {
    if cfg!(target_endian = "little") {
        out.extend_from_slice(bytemuck::cast_slice(values));
    } else {
        values
            .iter()
            .for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
    }
}

/// A cursor that reports where a short file ends.
struct Reader<'a> {
    bytes: &'a [u8],
    offset: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, section: &'static str, len: usize) -> Result<&'a [u8], CheckpointErrorKind> {
        let available = self.bytes.len() - self.offset;
        if len > available {
            return Err(CheckpointErrorKind::Truncated {
                section,
                offset: self.offset,
                needed: len,
                len: self.bytes.len(),
            });
        }
        let out = &self.bytes[self.offset..self.offset + len];
        self.offset += len;
        Ok(out)
    }

    fn array<const K: usize>(
        &mut self,
        section: &'static str,
    ) -> Result<[u8; K], CheckpointErrorKind> {
        let bytes = self.take(section, K)?;
        let mut out = [0u8; K];
        out.copy_from_slice(bytes);
        Ok(out)
    }

    fn words<const K: usize>(
        &mut self,
        section: &'static str,
        count: usize,
    ) -> Result<impl Iterator<Item = [u8; K]> + 'a, CheckpointErrorKind> {
        let len = count
            .checked_mul(K)
            .ok_or(CheckpointErrorKind::Header(format!(
                "{section}: {count} entries"
            )))?;
        let bytes = self.take(section, len)?;
        Ok(bytes.chunks_exact(K).map(|c| {
            let mut w = [0u8; K];
            w.copy_from_slice(c);
            w
        }))
    }

    fn f32s(
        &mut self,
        section: &'static str,
        count: usize,
    ) -> Result<Vec<f32>, CheckpointErrorKind> {
        if cfg!(target_endian = "little") {
            // The bulk of a checkpoint: one copy instead of a loop (the bytes may be unaligned).
            let len = count
                .checked_mul(4)
                .ok_or(CheckpointErrorKind::Header(format!(
                    "{section}: {count} entries"
                )))?;
            return Ok(bytemuck::pod_collect_to_vec(self.take(section, len)?));
        }
        Ok(self
            .words::<4>(section, count)?
            .map(f32::from_le_bytes)
            .collect())
    }

    fn f64s(
        &mut self,
        section: &'static str,
        count: usize,
    ) -> Result<Vec<f64>, CheckpointErrorKind> {
        Ok(self
            .words::<8>(section, count)?
            .map(f64::from_le_bytes)
            .collect())
    }

    /// `count` rows of `K` f64, stored flat (poses, points and their moments).
    fn f64_rows<const K: usize>(
        &mut self,
        section: &'static str,
        count: usize,
    ) -> Result<Vec<[f64; K]>, CheckpointErrorKind> {
        let flat = self.f64s(section, count.saturating_mul(K))?;
        Ok(flat
            .chunks_exact(K)
            .map(|row| std::array::from_fn(|k| row[k]))
            .collect())
    }

    fn u64s(
        &mut self,
        section: &'static str,
        count: usize,
    ) -> Result<Vec<u64>, CheckpointErrorKind> {
        Ok(self
            .words::<8>(section, count)?
            .map(u64::from_le_bytes)
            .collect())
    }
}

/// Writes `checkpoint` to `path` atomically.
pub fn save(path: &Path, checkpoint: &Checkpoint) -> Result<(), CheckpointError> {
    let err = |kind| CheckpointError {
        path: path.to_path_buf(),
        kind,
    };
    let bytes = checkpoint.to_bytes().map_err(err)?;
    crate::io::write_atomic(path, &bytes).map_err(|e| err(e.into()))
}

/// Reads and validates the checkpoint at `path`.
pub fn load(path: &Path) -> Result<Checkpoint, CheckpointError> {
    let err = |kind| CheckpointError {
        path: path.to_path_buf(),
        kind,
    };
    let bytes = std::fs::read(path).map_err(|e| err(e.into()))?;
    Checkpoint::from_bytes(&bytes).map_err(err)
}

#[cfg(test)]
mod tests;
