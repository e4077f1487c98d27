//! Focal lengths of cameras without a prior, from the fundamental matrices of the view graph
//! (GLOMAP's view-graph calibration, run before relative poses).
//!
//! For a pair with fundamental matrix F (x_jᵀ·F·x_i = 0 in pixels) and intrinsics K = T·D
//! (T shifts the principal point, D = diag(f_x, f_y, 1)), E = D_j·G·D_i with G = T_jᵀ·F·T_i must be
//! an essential matrix: its two non-zero singular values are equal. Each pair contributes the
//! residual d = (σ₁ − σ₂)/(σ₁ + σ₂) (Mendonça and Cipolla's self-calibration criterion; GLOMAP
//! uses Fetzer et al.'s form of the same Kruppa constraint), and each free camera's focal is
//! f = f₀·e^θ. With the singular vectors of E, ∂σ_k/∂θ_i = σ_k·(1 − v_k,z²) and
//! ∂σ_k/∂θ_j = σ_k·(1 − u_k,z²), which gives an exact Jacobian for Levenberg–Marquardt.
//!
//! Why the mapper needs it: with COLMAP's guess 1.2·max(w, h) for every camera, an internet photo
//! whose true focal is twice that fits its pairs' essential matrices badly (the 1 px MSAC loses
//! its inliers), and bundle adjustment then crawls along the focal–depth valley from a wrong
//! start (sacre-coeur: every BA round ran into its iteration cap, 6.8° from COLMAP's rotations).

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use crate::camera::Camera;

/// Options for [`calibrate_focals`].
#[derive(Clone, Debug, PartialEq)]
pub struct FocalCalibrationOptions {
    /// Run the calibration; default true (GLOMAP runs its `ViewGraphCalibrator` on every
    /// reconstruction; it changes nothing when every camera has a focal prior).
    pub enabled: bool,
    /// Cauchy loss scale on the residual d (dimensionless, 0..1). GLOMAP uses 0.01 on Fetzer's
    /// residual (a relative focal error); *chosen*: 0.01 for d too, which is of the same order
    /// (a 10% focal error gives d ≈ 0.01–0.05 for the pairs of sacre-coeur).
    pub loss_scale: f64,
    /// Calibrated focals below this fraction of the start are rejected (the camera keeps its
    /// start). GLOMAP `thres_lower_ratio`: 0.1; *chosen*: 0.25. From COLMAP's guess
    /// 1.2·max(w, h) (a 45° field of view) the bounds 0.25..4 allow fields of view of 128° to
    /// 12°, and they reject what a degenerate pair set produces: nerf-chair without its focal
    /// prior (every optical axis through the object's centre) ran to 0.15× the true focal and
    /// cost 4 of 13 images, 1.3° instead of 0.58° vs GT; held at its start by these bounds, the
    /// mapper gives the chair's usual model (13 images, 0.58°). sacre-coeur's calibrated focals
    /// move by 0.61–1.58×.
    pub min_focal_ratio: f64,
    /// Calibrated focals above this multiple of the start are rejected; GLOMAP
    /// `thres_higher_ratio`: 10; *chosen*: 4 (see `min_focal_ratio`).
    pub max_focal_ratio: f64,
    /// Pairs with fewer inlier matches give no residual (their F is too noisy to constrain a
    /// focal). *Chosen*: 30, the relative-pose inlier floor (SPEC §2.1).
    pub min_matches: usize,
    /// A camera stays at its start unless one of its pairs has an axis offset ([`axis_offset`])
    /// of at least this much: when every pair's principal point lies within this fraction of
    /// the focal of the epipolar line of the other's, their optical axes (nearly) meet, the
    /// configuration in which F does not determine the focals (Bougnoux; Sturm). Default 0 (off,
    /// as GLOMAP). Measured (release, 2026-12-13): it does not separate the cases — on nerf-chair
    /// with its focal prior removed (cameras all looking at the object's centre) the one shared
    /// camera's best pair has 0.041 and its calibration runs away (0.15× the true focal), but on
    /// sacre-coeur a camera whose best pair has 0.017 calibrates to within 3% of COLMAP's focal,
    /// and gating at 0.05 cost sacre-coeur 150 points and a second BA round of 9 iterations.
    /// The focal ratio bounds catch the chair's runaway instead.
    pub min_axis_offset: f64,
    /// Levenberg–Marquardt iterations; GLOMAP `OptimizationBaseOptions`: 100.
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction; Ceres' default
    /// function tolerance 1e-6.
    pub function_tolerance: f64,
}

impl Default for FocalCalibrationOptions {
    fn default() -> Self {
        FocalCalibrationOptions {
            enabled: true,
            loss_scale: 0.01,
            min_focal_ratio: 0.25,
            max_focal_ratio: 4.0,
            min_matches: 30,
            min_axis_offset: 0.0,
            max_iterations: 100,
            function_tolerance: 1e-6,
        }
    }
}

/// One pair's constraint: cameras (indices into the camera slice) and F with x_jᵀ·F·x_i = 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CalibrationPair {
    pub camera_i: usize,
    pub camera_j: usize,
    pub fundamental: Matrix3<f64>,
}

/// What [`calibrate_focals`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct FocalCalibration {
    /// Per camera: the factor its focal length(s) were multiplied by (1 when held or rejected).
    pub focal_scale: Vec<f64>,
    /// Cameras that were free and whose calibrated focal stayed within the ratio bounds.
    pub calibrated: Vec<usize>,
    /// Free cameras whose calibrated focal left the bounds (they keep their start).
    pub rejected: Vec<usize>,
    /// Residual pairs used.
    pub pairs: usize,
    /// Levenberg–Marquardt iterations (accepted and rejected steps).
    pub iterations: usize,
    /// ½·Σ ρ(d²) before and after.
    pub initial_cost: f64,
    pub final_cost: f64,
}

/// The residual d of one pair and its derivatives wrt θ_i and θ_j (the log focal scales of the
/// two cameras), at focals `camera_i`, `camera_j` scaled by e^θ. None when G is (numerically)
/// zero or E has rank < 2.
pub fn pair_residual(
    fundamental: &Matrix3<f64>,
    camera_i: &Camera,
    camera_j: &Camera,
    theta_i: f64,
    theta_j: f64,
) -> Option<(f64, f64, f64)> {
    let shift = |c: &Camera| {
        let (cx, cy) = c.principal_point();
        Matrix3::new(1.0, 0.0, cx, 0.0, 1.0, cy, 0.0, 0.0, 1.0)
    };
    let diag = |c: &Camera, theta: f64| {
        let (fx, fy) = c.focal();
        let s = theta.exp();
        Matrix3::from_diagonal(&Vector3::new(fx * s, fy * s, 1.0))
    };
    let g = shift(camera_j).transpose() * fundamental * shift(camera_i);
    let norm = g.norm();
    if !(norm.is_finite() && norm > 0.0) {
        return None;
    }
    let e = diag(camera_j, theta_j) * (g / norm) * diag(camera_i, theta_i);
    let e = e / e.norm();
    let svd = e.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let s = svd.singular_values;
    // Indices of the two largest singular values (nalgebra does not promise an order).
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| s[b].total_cmp(&s[a]));
    let (k1, k2) = (order[0], order[1]);
    let (s1, s2) = (s[k1], s[k2]);
    if s2.is_nan() || s2 <= 1e-12 * s1 {
        return None;
    }
    let d = (s1 - s2) / (s1 + s2);
    let a = |k: usize| 1.0 - v_t[(k, 2)] * v_t[(k, 2)];
    let b = |k: usize| 1.0 - u[(2, k)] * u[(2, k)];
    let factor = 2.0 * s1 * s2 / ((s1 + s2) * (s1 + s2));
    Some((d, factor * (a(k1) - a(k2)), factor * (b(k1) - b(k2))))
}

/// Distance of image j's principal point from the epipolar line of image i's, divided by
/// image j's mean focal: the sine of the angle between j's optical axis and the plane through
/// i's axis and the baseline. Larger of the two directions; None for a degenerate line.
pub fn axis_offset(
    fundamental: &Matrix3<f64>,
    camera_i: &Camera,
    camera_j: &Camera,
) -> Option<f64> {
    let point = |c: &Camera| {
        let (cx, cy) = c.principal_point();
        Vector3::new(cx, cy, 1.0)
    };
    let (pi, pj) = (point(camera_i), point(camera_j));
    let one_way = |f: &Matrix3<f64>, from: &Vector3<f64>, to: &Vector3<f64>, focal: f64| {
        let line = f * from;
        let norm = line.x.hypot(line.y);
        (norm > 0.0 && norm.is_finite()).then(|| line.dot(to).abs() / norm / focal)
    };
    let ij = one_way(fundamental, &pi, &pj, camera_j.mean_focal())?;
    let ji = one_way(&fundamental.transpose(), &pj, &pi, camera_i.mean_focal())?;
    Some(ij.max(ji))
}

fn cauchy(s: f64, scale: f64) -> (f64, f64) {
    let a2 = scale * scale;
    (a2 * (1.0 + s / a2).ln(), 1.0 / (1.0 + s / a2))
}

/// Multiplies the focal length(s) of the cameras with `free[c]` by the factor that makes the
/// pairs' E = K_jᵀ·F·K_i closest to essential (robustly, see the module doc); other cameras are
/// held. Cameras are updated in place; the returned record says which moved and by how much.
pub fn calibrate_focals(
    cameras: &mut [Camera],
    free: &[bool],
    pairs: &[CalibrationPair],
    options: &FocalCalibrationOptions,
) -> FocalCalibration {
    let mut param_of = vec![usize::MAX; cameras.len()];
    let pairs: Vec<CalibrationPair> = pairs
        .iter()
        .filter(|p| {
            p.camera_i < cameras.len()
                && p.camera_j < cameras.len()
                && (free.get(p.camera_i) == Some(&true) || free.get(p.camera_j) == Some(&true))
                && p.fundamental.iter().all(|x| x.is_finite())
        })
        .copied()
        .collect();
    // A camera is calibrated only when one of its pairs looks at the scene off the other's
    // axis; the others keep their start but still constrain their partners.
    let mut informative = vec![false; cameras.len()];
    for p in &pairs {
        let offset = axis_offset(&p.fundamental, &cameras[p.camera_i], &cameras[p.camera_j]);
        if offset.is_some_and(|o| o >= options.min_axis_offset) {
            informative[p.camera_i] = true;
            informative[p.camera_j] = true;
        }
    }
    let free: Vec<bool> = (0..cameras.len())
        .map(|c| free.get(c) == Some(&true) && informative[c])
        .collect();
    let pairs: Vec<CalibrationPair> = pairs
        .into_iter()
        .filter(|p| free[p.camera_i] || free[p.camera_j])
        .collect();
    let mut num_params = 0;
    for p in &pairs {
        for c in [p.camera_i, p.camera_j] {
            if free[c] && param_of[c] == usize::MAX {
                param_of[c] = num_params;
                num_params += 1;
            }
        }
    }
    let mut result = FocalCalibration {
        focal_scale: vec![1.0; cameras.len()],
        calibrated: Vec::new(),
        rejected: Vec::new(),
        pairs: pairs.len(),
        iterations: 0,
        initial_cost: 0.0,
        final_cost: 0.0,
    };
    if num_params == 0 {
        return result;
    }
    let (lower, upper) = (options.min_focal_ratio.ln(), options.max_focal_ratio.ln());
    let theta_of = |theta: &DVector<f64>, c: usize| {
        if param_of[c] == usize::MAX {
            0.0
        } else {
            theta[param_of[c]]
        }
    };
    let cost = |theta: &DVector<f64>| -> f64 {
        pairs
            .iter()
            .filter_map(|p| {
                let (ti, tj) = (theta_of(theta, p.camera_i), theta_of(theta, p.camera_j));
                pair_residual(
                    &p.fundamental,
                    &cameras[p.camera_i],
                    &cameras[p.camera_j],
                    ti,
                    tj,
                )
            })
            .map(|(d, _, _)| 0.5 * cauchy(d * d, options.loss_scale).0)
            .sum()
    };
    let mut theta = DVector::<f64>::zeros(num_params);
    let mut current = cost(&theta);
    result.initial_cost = current;
    let mut lambda = 1e-4;
    while result.iterations < options.max_iterations {
        result.iterations += 1;
        // IRLS-weighted Gauss–Newton system of the robust cost.
        let mut h = DMatrix::<f64>::zeros(num_params, num_params);
        let mut g = DVector::<f64>::zeros(num_params);
        for p in &pairs {
            let (ti, tj) = (theta_of(&theta, p.camera_i), theta_of(&theta, p.camera_j));
            let Some((d, di, dj)) = pair_residual(
                &p.fundamental,
                &cameras[p.camera_i],
                &cameras[p.camera_j],
                ti,
                tj,
            ) else {
                continue;
            };
            let w = cauchy(d * d, options.loss_scale).1;
            let mut jac: Vec<(usize, f64)> = Vec::with_capacity(2);
            for (c, dc) in [(p.camera_i, di), (p.camera_j, dj)] {
                if param_of[c] == usize::MAX {
                    continue;
                }
                match jac.iter_mut().find(|(k, _)| *k == param_of[c]) {
                    Some(entry) => entry.1 += dc,
                    None => jac.push((param_of[c], dc)),
                }
            }
            for &(a, ja) in &jac {
                g[a] += w * ja * d;
                for &(b, jb) in &jac {
                    h[(a, b)] += w * ja * jb;
                }
            }
        }
        let mut accepted = false;
        while lambda < 1e12 {
            let mut damped = h.clone();
            for k in 0..num_params {
                damped[(k, k)] += lambda * (h[(k, k)] + 1e-12);
            }
            let Some(chol) = damped.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let step = chol.solve(&(-&g));
            let candidate = (&theta + &step).map(|t| t.clamp(lower, upper));
            let trial = cost(&candidate);
            if trial < current {
                let decrease = (current - trial) / current.max(f64::MIN_POSITIVE);
                theta = candidate;
                current = trial;
                lambda = (lambda / 3.0).max(1e-12);
                accepted = true;
                if decrease < options.function_tolerance {
                    lambda = f64::INFINITY; // converged: leave the outer loop below
                }
                break;
            }
            lambda *= 10.0;
        }
        if !accepted || !lambda.is_finite() {
            break;
        }
    }
    result.final_cost = current;
    for (c, camera) in cameras.iter_mut().enumerate() {
        if param_of[c] == usize::MAX {
            continue;
        }
        let t = theta[param_of[c]];
        // A focal on the bound is the optimizer running away (a degenerate pair set), not an
        // estimate: keep the start, as GLOMAP does for ratios outside its bounds.
        if t <= lower + 1e-9 || t >= upper - 1e-9 {
            result.rejected.push(c);
            continue;
        }
        let scale = t.exp();
        for f in camera
            .params
            .iter_mut()
            .take(camera.model.num_focal_params())
        {
            *f *= scale;
        }
        result.focal_scale[c] = scale;
        result.calibrated.push(c);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::CameraModel;
    use crate::ids::CameraId;
    use nalgebra::{Rotation3, Vector3};

    fn camera(id: u32, f: f64) -> Camera {
        Camera::new(
            CameraId(id),
            CameraModel::SimplePinhole,
            800,
            600,
            vec![f, 400.0, 300.0],
        )
        .unwrap()
    }

    fn intrinsics(c: &Camera) -> Matrix3<f64> {
        let (fx, fy) = c.focal();
        let (cx, cy) = c.principal_point();
        Matrix3::new(fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0)
    }

    /// F of cam_j_from_cam_i = (R, t) for the true cameras.
    fn fundamental(ci: &Camera, cj: &Camera, r: &Rotation3<f64>, t: &Vector3<f64>) -> Matrix3<f64> {
        let e = t.cross_matrix() * r.matrix();
        let ki = intrinsics(ci).try_inverse().unwrap();
        let kj = intrinsics(cj).try_inverse().unwrap();
        kj.transpose() * e * ki
    }

    #[test]
    fn residual_vanishes_at_the_true_focals_and_its_jacobian_matches_finite_differences() {
        let (ci, cj) = (camera(1, 900.0), camera(2, 1500.0));
        let r = Rotation3::from_euler_angles(0.1, -0.3, 0.05);
        let t = Vector3::new(1.0, 0.2, 0.3);
        let f = fundamental(&ci, &cj, &r, &t) * 123.0;
        let (d, _, _) = pair_residual(&f, &ci, &cj, 0.0, 0.0).unwrap();
        assert!(d < 1e-9, "d = {d}");
        for (ti, tj) in [(0.3, -0.2), (-0.5, 0.4), (0.1, 0.1)] {
            let (d, di, dj) = pair_residual(&f, &ci, &cj, ti, tj).unwrap();
            assert!(d > 1e-3, "a wrong focal must show: d = {d}");
            let h = 1e-6;
            let fd =
                |dti: f64, dtj: f64| pair_residual(&f, &ci, &cj, ti + dti, tj + dtj).unwrap().0;
            let fdi = (fd(h, 0.0) - fd(-h, 0.0)) / (2.0 * h);
            let fdj = (fd(0.0, h) - fd(0.0, -h)) / (2.0 * h);
            assert!((fdi - di).abs() < 1e-6 * (1.0 + di.abs()), "{fdi} vs {di}");
            assert!((fdj - dj).abs() < 1e-6 * (1.0 + dj.abs()), "{fdj} vs {dj}");
        }
    }

    #[test]
    fn recovers_focals_of_a_camera_network_from_a_wrong_start() {
        let truth = [700.0, 1100.0, 1800.0, 2600.0, 950.0];
        let (cameras, result) = calibrate_network(&truth);
        assert_eq!(result.calibrated, vec![1, 2, 3, 4]);
        assert!(result.rejected.is_empty());
        assert!(result.final_cost < 1e-3 * result.initial_cost);
        for (camera, &f) in cameras.iter().zip(&truth) {
            let relative = (camera.mean_focal() - f).abs() / f;
            assert!(relative < 1e-3, "{} vs {f}", camera.mean_focal());
        }
        assert_eq!(result.focal_scale[0], 1.0);
    }

    #[test]
    fn a_focal_beyond_the_ratio_bounds_keeps_its_start() {
        // Camera 3's true focal is 6× its start of 960 px, beyond the bound of 4×.
        let (cameras, result) = calibrate_network(&[700.0, 1100.0, 1800.0, 5760.0, 950.0]);
        assert!(result.rejected.contains(&3), "{result:?}");
        assert_eq!(cameras[3].mean_focal(), 960.0);
        assert_eq!(result.focal_scale[3], 1.0);
    }

    /// Five cameras on an arc with true focals `truth`; camera 0 held at its truth, the others
    /// started at 960 px and calibrated.
    fn calibrate_network(truth: &[f64]) -> (Vec<Camera>, FocalCalibration) {
        let true_cameras: Vec<Camera> = truth
            .iter()
            .enumerate()
            .map(|(k, &f)| camera(k as u32 + 1, f))
            .collect();
        // Cameras on an arc, each looking a little away from the common centre: optical axes that
        // all meet in one point would make the focals unobservable (Bougnoux's degeneracy).
        let poses: Vec<(Rotation3<f64>, Vector3<f64>)> = (0..truth.len())
            .map(|k| {
                let yaw = -0.6 + 0.3 * k as f64;
                let pitch = 0.1 * (k as f64 - 2.0);
                let look = Rotation3::from_euler_angles(pitch, yaw, 0.02 * k as f64);
                let centre = look.inverse() * Vector3::new(0.0, 0.0, -5.0);
                let tilt = Rotation3::from_euler_angles(0.15 * (k as f64 - 1.5), 0.1, -0.05);
                let r = tilt * look;
                (r, -(r * centre))
            })
            .collect();
        let mut pairs = Vec::new();
        for i in 0..truth.len() {
            for j in i + 1..truth.len() {
                let (ri, ti) = &poses[i];
                let (rj, tj) = &poses[j];
                let r = rj * ri.inverse();
                let t = tj - r * ti;
                pairs.push(CalibrationPair {
                    camera_i: i,
                    camera_j: j,
                    fundamental: fundamental(&true_cameras[i], &true_cameras[j], &r, &t),
                });
            }
        }
        // COLMAP's guess for every camera, camera 0 held at its true focal.
        let mut cameras: Vec<Camera> = (0..truth.len())
            .map(|k| camera(k as u32 + 1, if k == 0 { truth[0] } else { 960.0 }))
            .collect();
        let free = [false, true, true, true, true];
        let result = calibrate_focals(
            &mut cameras,
            &free,
            &pairs,
            &FocalCalibrationOptions::default(),
        );
        (cameras, result)
    }

    #[test]
    fn holds_every_camera_with_a_prior() {
        let mut cameras = vec![camera(1, 900.0), camera(2, 900.0)];
        let pairs = [CalibrationPair {
            camera_i: 0,
            camera_j: 1,
            fundamental: Matrix3::new(0.0, -1.0, 0.5, 1.0, 0.0, -0.2, -0.4, 0.3, 0.0),
        }];
        let result = calibrate_focals(
            &mut cameras,
            &[false, false],
            &pairs,
            &FocalCalibrationOptions::default(),
        );
        assert_eq!(result.pairs, 0);
        assert!(result.calibrated.is_empty());
        assert_eq!(cameras[0].params[0], 900.0);
    }
}
