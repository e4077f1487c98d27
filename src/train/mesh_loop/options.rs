//! [`MeshLoopOptions`]: the mesh phase's options (`[train.mesh]`), with their sources.

use serde::{Deserialize, Serialize};

use crate::mesh::smoothers::SmoothingRecipe;

/// Options of the mesh-in-the-loop phase (SPEC §5: MILo's schedule and losses, Meshfacto's
/// smoothers). Off unless `enabled` (`glomesh train --mesh`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeshLoopOptions {
    /// `--mesh`: run the mesh phase.
    pub enabled: bool,
    /// The phase starts at this fraction of the run's steps (MILo's fast schedule: mesh losses
    /// from 8k of 18k iterations, 0.44).
    pub start_fraction: f64,
    /// A mesh step every this many steps once started (MILo: every step).
    pub every: u32,
    /// Delaunay of the pivots every this many steps of the phase, and after every MCMC
    /// refinement (SPEC §5: every 500 and after densification).
    pub delaunay_every: u32,
    /// The SDF is reset by TSDF fusion at the phase's start and every this many steps of it
    /// (MILo `sdf_reset_interval` 500; 0: only at the start) ...
    pub sdf_reset_every: u32,
    /// ... until this fraction of the run's steps; after it the SDF only learns. MILo stops its
    /// resets before the end; *chosen*: 1.0 (reset to the end), because the learned values go
    /// stale where Gaussians move: on spot-mini (GT poses, 2,000 steps at 200², one run each)
    /// `glomesh mesh --learned-sdf` measured a Chamfer of 2.29% with the last reset at step 1,389
    /// (stop 0.8), 2.65% with the SDF's rate at 0 (so learning is not what breaks it), and
    /// 0.70% (F-score 0.37 → 0.77) with the last reset at 1,889 (stop 1.0); the fused mesh
    /// stayed at 0.52–0.54%.
    pub sdf_reset_stop_fraction: f64,
    /// Most pivots (9 per Gaussian; above it the most opaque Gaussians are used). Sized for
    /// lavapipe: the CPU marching tets and Delaunay run on every mesh step / reset (MILo's
    /// `verylowres` is 270k).
    pub max_pivots: usize,
    /// Adam's rate of the SDF logits, per step (chosen with the smoother weights, see
    /// `SMOOTHING_SCALE`: 0.01 let the logits random-walk across the surface between resets).
    pub sdf_lr: f64,
    /// `w_D` of L_MD (SPEC §5, MILo 0.05).
    pub depth_weight: f64,
    /// `w_N` of L_MN (SPEC §5, MILo 0.05).
    pub normal_weight: f64,
    /// λ of the uniform Laplacian (Meshfacto 10, scaled: `SMOOTHING_SCALE`; 0: off).
    pub uniform_laplacian: f64,
    /// λ of the edge-length loss (Meshfacto 10, scaled; 0: off).
    pub edge_length: f64,
    /// λ of the normal low-pass (1 as [`SmoothingRecipe`], scaled; 0: off).
    pub normal_lowpass: f64,
    /// Exponent k of the normal low-pass (Meshfacto 2: keeps sharp edges).
    pub normal_k: f64,
    /// TSDF truncation of the resets, as a fraction of the camera radius (as `glomesh mesh`:
    /// 0.1, measured there; SPEC's 2e-3 puts every crossing at an edge's midpoint when fused
    /// alone).
    pub truncation: f64,
    /// A pixel whose splat opacity is below this is background in the TSDF (0.5).
    pub min_alpha: f64,
    /// Mip-Splatting's 3D filter on the pivots' scales (0.2, as `glomesh mesh`).
    pub filter_3d: f64,
    /// MILo/GOF's edge filter in marching tets.
    pub edge_filter: bool,
    /// The pivots' Delaunay: "rust" (ours, default) or "cgal" (the reference).
    pub delaunay: crate::mesh::delaunay::DelaunayBackend,
}

/// Meshfacto's smoother weights (λ 10) are for its fine meshes, whose edges are ~10⁻³ of the
/// scene; a lavapipe-sized mesh has edges ~100× longer, and at λ 10 its uniform Laplacian
/// (≈ 0.3 against L_MD + L_MN ≈ 10⁻³) dissolved the surface and cost Chamfer. Measured on
/// spot-mini (GT poses, 2,000 steps at 200², eval-mesh of the fused mesh at 90k pivots):
/// λ 10 / lr 0.01: 0.728% Chamfer, F 0.818; λ 0.1 / lr 0.001: 0.488%, F 0.899; no mesh phase:
/// 0.556%, F 0.848. So the recipe's weights times 0.01.
const SMOOTHING_SCALE: f64 = 0.01;

impl Default for MeshLoopOptions {
    fn default() -> Self {
        let recipe = SmoothingRecipe::default();
        Self {
            enabled: false,
            start_fraction: 8.0 / 18.0,
            every: 1,
            delaunay_every: 500,
            sdf_reset_every: 500,
            sdf_reset_stop_fraction: 1.0,
            max_pivots: 90_000,
            sdf_lr: 0.001,
            depth_weight: 0.05,
            normal_weight: 0.05,
            uniform_laplacian: SMOOTHING_SCALE * recipe.uniform_laplacian,
            edge_length: SMOOTHING_SCALE * recipe.edge_length,
            normal_lowpass: SMOOTHING_SCALE * recipe.normal_lowpass,
            normal_k: recipe.normal_k,
            truncation: 0.1,
            min_alpha: 0.5,
            filter_3d: 0.2,
            edge_filter: true,
            delaunay: Default::default(),
        }
    }
}

impl MeshLoopOptions {
    /// The smoothers' weights as the mesh module's recipe.
    pub fn smoothing(&self) -> SmoothingRecipe {
        SmoothingRecipe {
            uniform_laplacian: self.uniform_laplacian,
            edge_length: self.edge_length,
            normal_lowpass: self.normal_lowpass,
            normal_k: self.normal_k,
        }
    }

    /// The first mesh step of a run of `steps` steps (1-based).
    pub fn start_step(&self, steps: u32) -> u32 {
        ((self.start_fraction * f64::from(steps)).ceil() as u32).max(1)
    }

    /// The first step at which the SDF no longer resets.
    pub fn reset_stop_step(&self, steps: u32) -> u32 {
        (self.sdf_reset_stop_fraction * f64::from(steps)).ceil() as u32
    }

    /// The first option out of its range (`glomesh train` prints it; `reconstruct`'s config
    /// check names the same field).
    pub fn check(&self) -> Result<(), BadMeshOption> {
        let bad = |field, value: &dyn ToString, what| {
            Err(BadMeshOption {
                field,
                value: value.to_string(),
                what,
            })
        };
        for (field, v) in [
            ("start_fraction", self.start_fraction),
            ("sdf_reset_stop_fraction", self.sdf_reset_stop_fraction),
            ("min_alpha", self.min_alpha),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(field, &v, "must lie in [0, 1]");
            }
        }
        for (field, v) in [
            ("sdf_lr", self.sdf_lr),
            ("depth_weight", self.depth_weight),
            ("normal_weight", self.normal_weight),
            ("uniform_laplacian", self.uniform_laplacian),
            ("edge_length", self.edge_length),
            ("normal_lowpass", self.normal_lowpass),
            ("normal_k", self.normal_k),
            ("filter_3d", self.filter_3d),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, &v, "must be a finite number >= 0");
            }
        }
        let t = self.truncation;
        if !(t.is_finite() && t > 0.0 && t <= 10.0) {
            return bad(
                "truncation",
                &t,
                "must be a fraction of the camera radius in (0, 10]",
            );
        }
        if self.every == 0 {
            return bad("every", &self.every, "must be at least 1");
        }
        if self.delaunay_every == 0 {
            return bad("delaunay_every", &self.delaunay_every, "must be at least 1");
        }
        if self.max_pivots < 9 {
            return bad(
                "max_pivots",
                &self.max_pivots,
                "must be at least 9 (one Gaussian)",
            );
        }
        Ok(())
    }
}

/// An option of `[train.mesh]` out of its range: `train.mesh.field = value: what`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("train.mesh.{field} = {value}: {what}")]
pub struct BadMeshOption {
    pub field: &'static str,
    pub value: String,
    pub what: &'static str,
}
