//! The held-out evaluation views (SPEC §7: "hold out every 8th image").
//!
//! Images are ranked by name (byte order of the UTF-8 names, as Python's `sorted` on `str` for
//! ASCII names) and rank `r` is held out when `r % every == offset`: with the defaults the
//! ranks 0, 8, 16, … — the Mip-NeRF 360 / 3DGS (`llffhold = 8`, `idx % 8 == 0` over the
//! name-sorted cameras) and gsplat (`test_every = 8`) convention that the paper's MipNeRF360
//! numbers use.
//!
//! # Held-out poses
//! Held-out images never enter the photometric loss. SPEC §7 and GloSplat say nothing about
//! their poses; the default here, [`HeldOutPoses::RefineByBa`], keeps their observations in the
//! joint-BA problem, so their poses are refined by L_BA alone and follow the training poses as
//! the joint optimization moves them (the Mip-NeRF 360 protocol runs SfM on all images, test
//! images included, so their keypoints are already part of the geometry; no pixel of a held-out
//! image reaches the Gaussians). Without this, training poses drift away from the frozen SfM test
//! poses and the test renders are misaligned by the drift, which PSNR punishes.
//! [`HeldOutPoses::Frozen`] keeps the SfM poses (the usual 3DGS evaluation).

use std::collections::BTreeSet;

/// What happens to the poses of held-out images during training.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeldOutPoses {
    /// Refined by L_BA only (module docs). Default.
    #[default]
    RefineByBa,
    /// Kept at their SfM values.
    Frozen,
}

/// How the evaluation views are chosen.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SplitOptions {
    /// Hold out one image in `every` (SPEC §7: 8; 0 holds out nothing).
    pub every: usize,
    /// Held-out name ranks are `offset, offset + every, …` (3DGS / gsplat: 0).
    pub offset: usize,
    pub held_out_poses: HeldOutPoses,
}

impl Default for SplitOptions {
    fn default() -> Self {
        Self {
            every: 8,
            offset: 0,
            held_out_poses: HeldOutPoses::default(),
        }
    }
}

/// Bad split input.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SplitError {
    #[error("image name {0:?} appears twice; the split ranks images by name")]
    DuplicateName(String),
    #[error("offset {offset} must be below every = {every}")]
    Offset { offset: usize, every: usize },
    #[error("holding out every {every}th image of {num_images} leaves no training image")]
    NoTrainingImage { every: usize, num_images: usize },
}

/// Which images train and which are held out; indices into the caller's image list.
#[derive(Clone, Debug, PartialEq)]
pub struct Split {
    /// Per input image: true when it is held out.
    pub held_out: Vec<bool>,
    /// Indices of training images, ascending.
    pub train: Vec<usize>,
    /// Indices of held-out images, ascending.
    pub test: Vec<usize>,
}

impl Split {
    /// The split of images named `names` (any order; the result indexes this slice).
    pub fn by_name<S: AsRef<str>>(names: &[S], options: &SplitOptions) -> Result<Self, SplitError> {
        let mut seen = BTreeSet::new();
        for name in names {
            if !seen.insert(name.as_ref()) {
                return Err(SplitError::DuplicateName(name.as_ref().to_string()));
            }
        }
        let n = names.len();
        let mut held_out = vec![false; n];
        if options.every > 0 {
            if options.offset >= options.every {
                return Err(SplitError::Offset {
                    offset: options.offset,
                    every: options.every,
                });
            }
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by(|&a, &b| names[a].as_ref().cmp(names[b].as_ref()));
            for (rank, &i) in order.iter().enumerate() {
                held_out[i] = rank % options.every == options.offset;
            }
        }
        if n > 0 && held_out.iter().all(|&h| h) {
            return Err(SplitError::NoTrainingImage {
                every: options.every,
                num_images: n,
            });
        }
        let train = (0..n).filter(|&i| !held_out[i]).collect();
        let test = (0..n).filter(|&i| held_out[i]).collect();
        Ok(Self {
            held_out,
            train,
            test,
        })
    }

    /// Per image: true when its pose must stay at the SfM value under `policy` (feed to
    /// [`super::pose_update::PoseAdam::frozen`], or-ed with the gauge freeze).
    pub fn frozen_poses(&self, policy: HeldOutPoses) -> Vec<bool> {
        match policy {
            HeldOutPoses::RefineByBa => vec![false; self.held_out.len()],
            HeldOutPoses::Frozen => self.held_out.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_eighth_by_name_from_rank_zero() {
        // 20 names given in reverse order; ranks by name are 0..20.
        let names: Vec<String> = (0..20).rev().map(|i| format!("img_{i:03}.jpg")).collect();
        let split = Split::by_name(&names, &SplitOptions::default()).unwrap();
        let mut test_names: Vec<&str> = split.test.iter().map(|&i| names[i].as_str()).collect();
        test_names.sort();
        assert_eq!(test_names, ["img_000.jpg", "img_008.jpg", "img_016.jpg"]);
        assert_eq!(split.train.len(), 17);
        assert!(split.train.iter().all(|&i| !split.held_out[i]));
        // Byte order of names, not numeric order: "10.jpg" < "9.jpg".
        let names = ["9.jpg", "10.jpg", "11.jpg"];
        let split = Split::by_name(&names, &SplitOptions::default()).unwrap();
        assert_eq!(split.test, vec![1]);
        assert_eq!(
            split.frozen_poses(HeldOutPoses::Frozen),
            [false, true, false]
        );
        assert_eq!(split.frozen_poses(HeldOutPoses::RefineByBa), [false; 3]);
    }

    #[test]
    fn bad_input_is_an_error() {
        let options = SplitOptions::default();
        assert_eq!(
            Split::by_name(&["a", "b", "a"], &options),
            Err(SplitError::DuplicateName("a".into()))
        );
        assert!(matches!(
            Split::by_name(&["a"], &options),
            Err(SplitError::NoTrainingImage { .. })
        ));
        let bad_offset = SplitOptions {
            offset: 8,
            ..Default::default()
        };
        assert!(matches!(
            Split::by_name(&["a", "b"], &bad_offset),
            Err(SplitError::Offset { .. })
        ));
        let none = SplitOptions {
            every: 0,
            ..Default::default()
        };
        assert!(Split::by_name(&["a"], &none).unwrap().test.is_empty());
    }
}
