//! Initial scene from a point cloud (SfM points), the 3DGS way: one isotropic Gaussian per point
//! with scale = root of the mean squared distance to its nearest neighbours, identity rotation,
//! low opacity, and DC colour from the point's RGB.

use std::collections::HashMap;

use nalgebra::Vector3;

use super::gaussians::{logit, Gaussians};
use super::sh::{rgb_to_dc, SH_COEFFS_MAX, SH_DEGREE_MAX};

/// Options for [`gaussians_from_points`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InitOptions {
    /// SH degree of the scene (coefficients above DC start at 0). 3DGS default 3.
    pub sh_degree: usize,
    /// Initial opacity in (0, 1) (3DGS / gsplat `init_opa` 0.1).
    pub opacity: f64,
    /// Neighbours averaged for the scale (3DGS `distCUDA2` uses 3).
    pub num_neighbors: usize,
    /// Lower bound on the mean squared neighbour distance, world units² (3DGS clamps at 1e-7),
    /// so that duplicate points do not give `log(0)`.
    pub min_dist_sq: f64,
    /// Points drawn for a model with poses and no points ([`random_points_in_view`]; 3DGS draws
    /// 100k for its synthetic scenes, 20k suits lavapipe).
    pub random_points: usize,
    /// A drawn point is kept where at least this fraction of the cameras see it.
    pub random_min_view_fraction: f64,
}

impl Default for InitOptions {
    fn default() -> Self {
        Self {
            sh_degree: 3,
            opacity: 0.1,
            num_neighbors: 3,
            min_dist_sq: 1e-7,
            random_points: 20_000,
            random_min_view_fraction: 0.75,
        }
    }
}

/// Bad input to [`gaussians_from_points`].
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum InitError {
    #[error("{points} points but {colors} colours")]
    LengthMismatch { points: usize, colors: usize },
    #[error("point {0} is not finite")]
    NonFinitePoint(usize),
    #[error("need at least 2 points to set scales from neighbour distances, got {0}")]
    TooFewPoints(usize),
    #[error("invalid options: {0}")]
    Options(String),
    #[error("the model has no 3D points to start the Gaussians from")]
    NoPoints,
    #[error("the model has no 3D points, and its {0} pinhole cameras share no view volume to draw random ones in")]
    NoCommonView(usize),
}

/// The initial Gaussians of a training run: one per model point, coloured by its RGB (SPEC §4).
pub fn initial_gaussians(
    model: &crate::io::colmap_model::SparseModel,
    options: &InitOptions,
) -> Result<Gaussians, InitError> {
    let points: Vec<Vector3<f64>> = model.points.values().map(|p| p.xyz).collect();
    let colors: Vec<[f64; 3]> = model
        .points
        .values()
        .map(|p| p.rgb.map(|c| c as f64 / 255.0))
        .collect();
    if points.is_empty() {
        return Err(InitError::NoPoints);
    }
    gaussians_from_points(&points, &colors, options)
}

/// The initial Gaussians of a model with poses and no points: mid-grey Gaussians at
/// [`random_points_in_view`] of its cameras (seeded); from the points otherwise.
pub fn initial_gaussians_or_random(
    model: &crate::io::colmap_model::SparseModel,
    options: &InitOptions,
    seed: u64,
) -> Result<Gaussians, InitError> {
    if !model.points.is_empty() {
        return initial_gaussians(model, options);
    }
    let cameras: Vec<(nalgebra::Isometry3<f64>, super::camera::Pinhole)> = model
        .images
        .values()
        .filter_map(|image| {
            let camera = model.cameras.get(&image.camera_id)?;
            Some((
                image.cam_from_world,
                super::camera::Pinhole::from_camera(camera)?,
            ))
        })
        .collect();
    let points = random_points_in_view(&cameras, options, seed);
    if points.len() < 2 {
        return Err(InitError::NoCommonView(cameras.len()));
    }
    let grey = vec![[0.5; 3]; points.len()];
    gaussians_from_points(&points, &grey, options)
}

/// Up to `options.random_points` points drawn uniformly (seeded) in a box around the point
/// nearest to every camera's optical axis, kept where at least `random_min_view_fraction` of the
/// cameras see them: the volume the cameras share. The box's half-size is the median camera
/// distance from that point times the widest half field of view. Forward-facing cameras (axes
/// near parallel) look at the mean centre pushed along the mean axis by the cameras' spread.
pub fn random_points_in_view(
    cameras: &[(nalgebra::Isometry3<f64>, super::camera::Pinhole)],
    options: &InitOptions,
    seed: u64,
) -> Vec<Vector3<f64>> {
    use nalgebra::{Matrix3, Point3};
    use rand::{Rng, SeedableRng};
    if cameras.is_empty() {
        return Vec::new();
    }
    let centres: Vec<Vector3<f64>> = cameras
        .iter()
        .map(|(p, _)| p.inverse().translation.vector)
        .collect();
    let axes: Vec<Vector3<f64>> = cameras
        .iter()
        .map(|(p, _)| p.rotation.inverse() * Vector3::z())
        .collect();
    let (mut a, mut b) = (Matrix3::zeros(), Vector3::zeros());
    for (c, d) in centres.iter().zip(&axes) {
        let m = Matrix3::identity() - d * d.transpose();
        a += m;
        b += m * c;
    }
    let mean = centres.iter().sum::<Vector3<f64>>() / centres.len() as f64;
    let spread = centres
        .iter()
        .map(|c| (c - mean).norm())
        .fold(0.0, f64::max)
        .max(1e-9);
    let target = match a.try_inverse() {
        Some(inv) if a.determinant().abs() > 1e-6 * cameras.len() as f64 => inv * b,
        _ => mean + (axes.iter().sum::<Vector3<f64>>()).normalize() * spread,
    };
    let mut distances: Vec<f64> = centres.iter().map(|c| (c - target).norm()).collect();
    distances.sort_by(f64::total_cmp);
    let half_fov = cameras
        .iter()
        .map(|(_, k)| (k.width as f64 / (2.0 * k.fx)).max(k.height as f64 / (2.0 * k.fy)))
        .fold(0.0, f64::max);
    let half = distances[distances.len() / 2] * half_fov;
    let needed = (options.random_min_view_fraction * cameras.len() as f64).ceil() as usize;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(options.random_points);
    for _ in 0..options.random_points.saturating_mul(200) {
        if out.len() == options.random_points {
            break;
        }
        let p = target + Vector3::from_fn(|_, _| rng.gen_range(-half..half));
        let seen = cameras
            .iter()
            .filter(|(pose, k)| {
                let x = pose * Point3::from(p);
                let (u, v) = (k.fx * x.x / x.z + k.cx, k.fy * x.y / x.z + k.cy);
                x.z > 0.0 && u >= 0.0 && v >= 0.0 && u < k.width as f64 && v < k.height as f64
            })
            .count();
        if seen >= needed.max(1) {
            out.push(p);
        }
    }
    out
}

/// One Gaussian per point; `colors_rgb` in [0, 1].
pub fn gaussians_from_points(
    points_world: &[Vector3<f64>],
    colors_rgb: &[[f64; 3]],
    options: &InitOptions,
) -> Result<Gaussians, InitError> {
    if points_world.len() != colors_rgb.len() {
        return Err(InitError::LengthMismatch {
            points: points_world.len(),
            colors: colors_rgb.len(),
        });
    }
    if let Some(i) = points_world
        .iter()
        .position(|p| !p.iter().all(|v| v.is_finite()))
    {
        return Err(InitError::NonFinitePoint(i));
    }
    if points_world.len() < 2 {
        return Err(InitError::TooFewPoints(points_world.len()));
    }
    let valid_opacity = options.opacity > 0.0 && options.opacity < 1.0;
    if !valid_opacity || options.num_neighbors == 0 || options.sh_degree > SH_DEGREE_MAX {
        return Err(InitError::Options(format!("{options:?}")));
    }
    let k = options.num_neighbors.min(points_world.len() - 1);
    let dist_sq = mean_knn_dist_sq(points_world, k);
    let mut g = Gaussians::empty(options.sh_degree);
    for (i, p) in points_world.iter().enumerate() {
        let mut sh = [[0.0; 3]; SH_COEFFS_MAX];
        sh[0] = colors_rgb[i].map(rgb_to_dc);
        let log_scale = 0.5 * dist_sq[i].max(options.min_dist_sq).ln();
        g.push(
            *p,
            Vector3::repeat(log_scale),
            [1.0, 0.0, 0.0, 0.0],
            logit(options.opacity),
            sh,
        );
    }
    Ok(g)
}

/// Mean squared distance from each point to its `k` nearest other points, `1 ≤ k < n`.
///
/// A uniform grid with about one point per cell; for each point the search visits cube shells of
/// cells outward until the k-th best distance is no farther than the nearest unvisited shell.
pub fn mean_knn_dist_sq(points: &[Vector3<f64>], k: usize) -> Vec<f64> {
    let n = points.len();
    let (mut lo, mut hi) = (points[0], points[0]);
    for p in points {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let extent = hi - lo;
    let max_extent = extent.max();
    // Cell edge: twice the side of a cube holding one point on average (over the occupied
    // dimensions), so that the k ≤ 3 nearest neighbours are usually found in the first shell.
    let dims: Vec<f64> = extent
        .iter()
        .copied()
        .filter(|&e| e > max_extent * 1e-9)
        .collect();
    let cell = if dims.is_empty() {
        1.0
    } else {
        let volume: f64 = dims.iter().product();
        2.0 * (volume / n as f64)
            .powf(1.0 / dims.len() as f64)
            .max(max_extent * 1e-6)
    };
    let key = |p: &Vector3<f64>| -> [i64; 3] {
        let c = (p - lo) / cell;
        [c.x.floor() as i64, c.y.floor() as i64, c.z.floor() as i64]
    };
    let mut grid: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    for (i, p) in points.iter().enumerate() {
        grid.entry(key(p)).or_default().push(i);
    }
    let max_shell = (max_extent / cell).ceil() as i64 + 1;

    let mut out = Vec::with_capacity(n);
    let mut best: Vec<f64> = Vec::with_capacity(k + 1);
    for (i, p) in points.iter().enumerate() {
        best.clear();
        let c = key(p);
        for r in 0..=max_shell {
            for dx in -r..=r {
                for dy in -r..=r {
                    for dz in -r..=r {
                        if dx.abs().max(dy.abs()).max(dz.abs()) != r {
                            continue; // inner cells were visited in earlier shells
                        }
                        let Some(members) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) else {
                            continue;
                        };
                        for &j in members {
                            if j == i {
                                continue;
                            }
                            let d = (points[j] - p).norm_squared();
                            if best.len() < k || d < best[k - 1] {
                                let pos = best.partition_point(|&b| b <= d);
                                best.insert(pos, d);
                                best.truncate(k);
                            }
                        }
                    }
                }
            }
            // Every unvisited cell is at least r·cell away from p.
            let reach = r as f64 * cell;
            if best.len() == k && best[k - 1] <= reach * reach {
                break;
            }
        }
        out.push(best.iter().sum::<f64>() / best.len() as f64);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn knn_matches_brute_force() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for (n, flat) in [(400, false), (300, true), (5, false)] {
            let pts: Vec<Vector3<f64>> = (0..n)
                .map(|_| {
                    let z = if flat { 0.0 } else { rng.gen_range(-1.0..1.0) };
                    Vector3::new(rng.gen_range(-3.0..3.0), rng.gen_range(0.0..0.5), z)
                })
                .collect();
            let k = 3.min(n - 1);
            let fast = mean_knn_dist_sq(&pts, k);
            for (i, p) in pts.iter().enumerate() {
                let mut d: Vec<f64> = pts
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != i)
                    .map(|(_, q)| (q - p).norm_squared())
                    .collect();
                d.sort_by(f64::total_cmp);
                let brute = d[..k].iter().sum::<f64>() / k as f64;
                assert!(
                    (fast[i] - brute).abs() <= 1e-12 * brute.max(1.0),
                    "n {n} i {i}: {} vs {brute}",
                    fast[i]
                );
            }
        }
    }

    #[test]
    fn lattice_gives_spacing_as_scale() {
        let mut pts = Vec::new();
        for x in 0..5 {
            for y in 0..5 {
                for z in 0..5 {
                    pts.push(Vector3::new(x as f64, y as f64, z as f64) * 0.5);
                }
            }
        }
        let colors = vec![[0.25, 0.5, 1.0]; pts.len()];
        let g = gaussians_from_points(&pts, &colors, &InitOptions::default()).unwrap();
        // Interior point (2, 2, 2): its 3 nearest neighbours are all 0.5 away.
        let i = 2 * 25 + 2 * 5 + 2;
        assert!((g.log_scales[i] - Vector3::repeat(0.5f64.ln())).norm() < 1e-12);
        assert!((g.opacity(i) - 0.1).abs() < 1e-12);
        assert!((g.sh[i][0][2] - rgb_to_dc(1.0)).abs() < 1e-15);
        assert_eq!(g.sh_degree, 3);
        // Duplicates are clamped, not log(0).
        let g = gaussians_from_points(
            &[Vector3::zeros(); 2],
            &[[0.0; 3]; 2],
            &InitOptions::default(),
        )
        .unwrap();
        assert!((g.log_scales[0].x - 0.5 * 1e-7f64.ln()).abs() < 1e-12);
        assert_eq!(
            gaussians_from_points(&[Vector3::zeros()], &[[0.0; 3]], &InitOptions::default()),
            Err(InitError::TooFewPoints(1))
        );
        let bad = [Vector3::zeros(), Vector3::new(f64::NAN, 0.0, 0.0)];
        assert_eq!(
            gaussians_from_points(&bad, &[[0.0; 3]; 2], &InitOptions::default()),
            Err(InitError::NonFinitePoint(1))
        );
    }
}
