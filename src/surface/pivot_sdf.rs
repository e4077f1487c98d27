//! `RUN/pivot_sdf.bin`: the SDF logits a mesh-phase run learned, 9 per Gaussian in the order of
//! `splats.ply` and of [`crate::mesh::pivots::gaussian_pivots`], for `glomesh mesh` to extract
//! the learned surface instead of fusing a new one.
//!
//! Layout (little endian): the magic line [`MAGIC`], the Gaussian count as `u64`, then
//! `9 × count` `f32` logits (occupancy = sigmoid(logit), [`crate::train::mesh_loop::chain`]).

use std::path::Path;

/// The file's name in a run directory.
pub const FILE_NAME: &str = "pivot_sdf.bin";

/// The first bytes of the file.
pub const MAGIC: &[u8] = b"glomesh pivot sdf v1\n";

/// A file that is not a pivot SDF of the scene it is read for.
#[derive(Debug, thiserror::Error)]
pub enum PivotSdfError {
    #[error("{}: {source}", path.display())]
    Io {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {message}", path.display())]
    Format {
        path: std::path::PathBuf,
        message: String,
    },
}

/// The file's bytes for `logits` (9 per Gaussian).
pub fn to_bytes(logits: &[f32]) -> Vec<u8> {
    let mut out = Vec::with_capacity(MAGIC.len() + 8 + 4 * logits.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&((logits.len() / 9) as u64).to_le_bytes());
    for v in logits {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Reads the logits of a scene of `num_gaussians` Gaussians; refuses another count, a short or
/// long file, and non-finite values.
pub fn read(path: &Path, num_gaussians: usize) -> Result<Vec<f32>, PivotSdfError> {
    let format = |message: String| PivotSdfError::Format {
        path: path.to_path_buf(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|source| PivotSdfError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let body = bytes
        .strip_prefix(MAGIC)
        .ok_or_else(|| format("not a glomesh pivot SDF file (bad magic line)".into()))?;
    let (count, values) = body
        .split_first_chunk::<8>()
        .ok_or_else(|| format("truncated before the Gaussian count".into()))?;
    let count = u64::from_le_bytes(*count);
    if count != num_gaussians as u64 {
        return Err(format(format!(
            "holds the SDF of {count} Gaussians, the splats have {num_gaussians}"
        )));
    }
    let expected = 36 * num_gaussians;
    if values.len() != expected {
        return Err(format(format!(
            "{} bytes of values, expected {expected} (9 f32 per Gaussian)",
            values.len()
        )));
    }
    let logits: Vec<f32> = values
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    if let Some(i) = logits.iter().position(|v| !v.is_finite()) {
        return Err(format(format!(
            "pivot {} of Gaussian {} has a non-finite logit {}",
            i % 9,
            i / 9,
            logits[i]
        )));
    }
    Ok(logits)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_refusals() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(FILE_NAME);
        let logits: Vec<f32> = (0..18).map(|i| i as f32 - 9.0).collect();
        std::fs::write(&path, to_bytes(&logits)).unwrap();
        assert_eq!(read(&path, 2).unwrap(), logits);
        let other = read(&path, 3).unwrap_err().to_string();
        assert!(
            other.contains("2 Gaussians") && other.contains("have 3"),
            "{other}"
        );
        let mut bytes = to_bytes(&logits);
        bytes.pop();
        std::fs::write(&path, &bytes).unwrap();
        assert!(read(&path, 2)
            .unwrap_err()
            .to_string()
            .contains("expected 72"));
        let mut nan = logits.clone();
        nan[10] = f32::NAN;
        std::fs::write(&path, to_bytes(&nan)).unwrap();
        let err = read(&path, 2).unwrap_err().to_string();
        assert!(err.contains("pivot 1 of Gaussian 1"), "{err}");
        std::fs::write(&path, b"junk").unwrap();
        assert!(read(&path, 2).unwrap_err().to_string().contains("magic"));
    }
}
