//! The mapper's model before it is written: COLMAP's normalization of the gauge (centre and
//! scale), and the checks that tell a degenerate model from a usable one.
//!
//! A bundle adjustment with a free scale can shrink a scene into a point (an object-centric
//! capture without a focal prior: every camera centre and point within 1.4e-6 units of one
//! another, reported as a success at 0.48 px), and a model can be consistent in its pixels yet
//! useless: every camera at one place, most points behind their cameras, or rays that meet at
//! grazing angles. Those are errors that say what is wrong, never a model on disk.

use nalgebra::{Point3, Vector3};
use serde::Serialize;

use crate::geometry::triangulation::max_triangulation_angle_deg;
use crate::geometry::{centre, rms_spread};
use crate::io::colmap_model::SparseModel;

/// Options of [`normalization`] and [`check_model`]; defaults COLMAP's where it has one.
#[derive(Clone, Debug, PartialEq)]
pub struct SanityOptions {
    /// Diagonal of the camera centres' percentile box after normalization, world units (COLMAP
    /// `Reconstruction::Normalize`: extent 10).
    pub extent: f64,
    /// Lower and upper percentiles of the camera centres per axis that span that box (COLMAP:
    /// 0.1 and 0.9, so a few far-off cameras do not set the scale).
    pub percentiles: (f64, f64),
    /// A model whose camera centres spread (RMS) less than this fraction of the median
    /// camera-to-point distance has collapsed: its cameras see the scene from one place.
    /// *Chosen*: 1e-3 (a 1 m object seen from 2 m with all cameras within 2 mm).
    pub min_spread_over_depth: f64,
    /// Fraction of observations whose point must lie in front of its camera. *Chosen*: 0.99
    /// (the filters drop every observation behind its camera; more than 1% left means the
    /// model's geometry is inconsistent).
    pub min_in_front_fraction: f64,
    /// The median over points of the largest ray angle must reach this, degrees. *Chosen*: 1.0,
    /// below COLMAP's 1.5° point filter, so that only a model whose points the filters should
    /// have dropped fails it.
    pub min_median_triangulation_angle_deg: f64,
    /// A model needs at least this many points. *Chosen*: 100, COLMAP's floor for the inliers of
    /// its initial pair (`init_min_num_inliers`): fewer points than one good pair gives do not
    /// pin a model (spot-render, 48 texture-poor renders: 6 images on 58 points, 7.9° from the
    /// exact poses, where COLMAP makes no model at all).
    pub min_points: usize,
    /// Every camera's focal over its larger image side must lie in this range (COLMAP
    /// `Mapper.min_focal_length_ratio` 0.1 and `max_focal_length_ratio` 10, its bogus-camera
    /// test). A focal that runs off to 1e6 px turns the cameras affine: bundle adjustment then
    /// fits any rotation about the optical axes (ethiopian-head with its static matches removed:
    /// 903 → 1,008,024 px at 0.46 px, 64.7% silhouette consistency).
    pub focal_ratio_range: (f64, f64),
}

impl Default for SanityOptions {
    fn default() -> Self {
        SanityOptions {
            extent: 10.0,
            percentiles: (0.1, 0.9),
            min_spread_over_depth: 1e-3,
            min_in_front_fraction: 0.99,
            min_median_triangulation_angle_deg: 1.0,
            min_points: 100,
            focal_ratio_range: (0.1, 10.0),
        }
    }
}

/// The similarity `x ↦ scale·(x − origin)` of COLMAP's `Reconstruction::Normalize`: the
/// percentile box of `centres` (per axis) is centred at 0 with diagonal `options.extent`. `None`
/// when the box is empty, not finite or has zero diagonal.
pub fn normalization(
    centres: &[Point3<f64>],
    options: &SanityOptions,
) -> Option<(Vector3<f64>, f64)> {
    if centres.is_empty() {
        return None;
    }
    let mut low = Vector3::zeros();
    let mut high = Vector3::zeros();
    for axis in 0..3 {
        let mut values: Vec<f64> = centres.iter().map(|c| c[axis]).collect();
        if values.iter().any(|v| !v.is_finite()) {
            return None;
        }
        values.sort_by(f64::total_cmp);
        let at = |q: f64| values[((values.len() - 1) as f64 * q).round() as usize];
        low[axis] = at(options.percentiles.0);
        high[axis] = at(options.percentiles.1);
    }
    let diagonal = (high - low).norm();
    (diagonal > 0.0 && diagonal.is_finite())
        .then(|| (0.5 * (low + high), options.extent / diagonal))
}

/// What [`check_model`] measured.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ModelHealth {
    /// RMS spread of the camera centres over the median camera-to-point distance.
    pub camera_spread_over_depth: f64,
    /// Observations whose point lies in front of its camera, as a fraction of all.
    pub in_front_fraction: f64,
    /// Median over points of the largest angle between two of its rays, degrees.
    pub median_triangulation_angle_deg: f64,
}

/// Measures `model` and refuses it, with the reason, when it is degenerate (see
/// [`SanityOptions`]) or holds a non-finite pose or point.
pub fn check_model(model: &SparseModel, options: &SanityOptions) -> Result<ModelHealth, String> {
    for image in model.images.values() {
        let pose = &image.cam_from_world;
        if !(pose.rotation.coords.iter().all(|v| v.is_finite())
            && pose.translation.vector.iter().all(|v| v.is_finite()))
        {
            return Err(format!("image {} has a non-finite pose", image.name));
        }
    }
    if let Some((id, _)) = model
        .points
        .iter()
        .find(|(_, p)| !p.xyz.iter().all(|v| v.is_finite()))
    {
        return Err(format!("point {} is not finite", id.0));
    }
    for camera in model.cameras.values() {
        let ratio = camera.mean_focal() / camera.width.max(camera.height).max(1) as f64;
        let (low, high) = options.focal_ratio_range;
        if !(low..=high).contains(&ratio) {
            return Err(format!(
                "camera {} ended at a focal of {:.1} px, {ratio:.3}× its larger side (outside \
                 {low}–{high}×): the focal is not determined by these images",
                camera.id.0,
                camera.mean_focal()
            ));
        }
    }
    let centres: Vec<Point3<f64>> = model
        .images
        .values()
        .map(|i| centre(&i.cam_from_world))
        .collect();
    let mut depths = Vec::new();
    let mut in_front = 0usize;
    let mut angles = Vec::with_capacity(model.points.len());
    for point in model.points.values() {
        let xyz = Point3::from(point.xyz);
        let mut poses = Vec::with_capacity(point.track.len());
        for (image_id, _) in &point.track {
            let Some(image) = model.images.get(image_id) else {
                continue;
            };
            let z = (image.cam_from_world * xyz).z;
            in_front += usize::from(z > 0.0);
            depths.push((xyz - centre(&image.cam_from_world)).norm());
            poses.push(image.cam_from_world);
        }
        angles.push(max_triangulation_angle_deg(&poses, &xyz));
    }
    if depths.is_empty() {
        return Err("no point is observed by a registered image".into());
    }
    if model.points.len() < options.min_points {
        return Err(format!(
            "only {} points hold the {} images together (at least {}): the matches are too few \
             to pin a model",
            model.points.len(),
            centres.len(),
            options.min_points
        ));
    }
    let median = |values: &mut Vec<f64>| {
        values.sort_by(f64::total_cmp);
        values[values.len() / 2]
    };
    let median_depth = median(&mut depths);
    let health = ModelHealth {
        camera_spread_over_depth: rms_spread(&centres) / median_depth,
        in_front_fraction: in_front as f64 / depths.len() as f64,
        median_triangulation_angle_deg: median(&mut angles),
    };
    // NaN (no spread at all over no depth) fails too.
    if health.camera_spread_over_depth.is_nan()
        || health.camera_spread_over_depth < options.min_spread_over_depth
    {
        return Err(format!(
            "the {} camera centres collapsed: they spread {:.3e} of the median distance to \
             their points ({:.3e} units), below {:.0e}",
            centres.len(),
            health.camera_spread_over_depth,
            median_depth,
            options.min_spread_over_depth
        ));
    }
    if health.in_front_fraction < options.min_in_front_fraction {
        return Err(format!(
            "only {:.1}% of the observations lie in front of their cameras",
            100.0 * health.in_front_fraction
        ));
    }
    if health.median_triangulation_angle_deg < options.min_median_triangulation_angle_deg {
        return Err(format!(
            "the median triangulation angle is {:.2}° (below {}°): too little parallax",
            health.median_triangulation_angle_deg, options.min_median_triangulation_angle_deg
        ));
    }
    Ok(health)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, CameraModel};
    use crate::geometry::pose_from_rotation_centre;
    use crate::ids::{CameraId, ImageId, Point3DId};
    use crate::io::colmap_model::{Image, Point3D};
    use nalgebra::UnitQuaternion;

    /// Eight cameras on a circle of `radius` in the plane z = 0, all looking along +z, and
    /// points near (0, 0, `depth`), each seen by every camera.
    fn ring_model(radius: f64, depth: f64) -> SparseModel {
        let mut model = SparseModel::default();
        for k in 0..8u32 {
            let angle = std::f64::consts::TAU * f64::from(k) / 8.0;
            let c = Point3::new(radius * angle.cos(), radius * angle.sin(), 0.0);
            model.images.insert(
                ImageId(k + 1),
                Image {
                    id: ImageId(k + 1),
                    camera_id: CameraId(1),
                    name: format!("{k}.png"),
                    cam_from_world: pose_from_rotation_centre(UnitQuaternion::identity(), &c),
                    points2d: Vec::new(),
                },
            );
        }
        for p in 0..20u32 {
            let xyz = Vector3::new(0.05 * f64::from(p % 5), 0.1 * f64::from(p / 5), depth);
            model.points.insert(
                Point3DId(u64::from(p) + 1),
                Point3D {
                    xyz,
                    rgb: [0; 3],
                    error: 0.0,
                    track: (1..=8).map(|k| (ImageId(k), p)).collect(),
                },
            );
        }
        model
    }

    #[test]
    fn a_sound_ring_passes_and_degenerate_models_are_refused() {
        let options = SanityOptions {
            min_points: 20,
            ..SanityOptions::default()
        };
        let error = check_model(&ring_model(1.0, 3.0), &SanityOptions::default()).unwrap_err();
        assert!(error.contains("only 20 points"), "{error}");
        let health = check_model(&ring_model(1.0, 3.0), &options).unwrap();
        assert!(health.camera_spread_over_depth > 0.2, "{health:?}");
        assert_eq!(health.in_front_fraction, 1.0);
        assert!(health.median_triangulation_angle_deg > 10.0, "{health:?}");

        // Every centre within 1e-7 of one another, the points 3 units away.
        let error = check_model(&ring_model(1e-7, 3.0), &options).unwrap_err();
        assert!(error.contains("collapsed"), "{error}");
        // The points behind every camera.
        let error = check_model(&ring_model(1.0, -3.0), &options).unwrap_err();
        assert!(error.contains("in front"), "{error}");
        // Points 250 ring radii away: rays within 0.5° of one another.
        let error = check_model(&ring_model(2.0, 500.0), &options).unwrap_err();
        assert!(error.contains("triangulation angle"), "{error}");

        // A focal within COLMAP's 0.1–10× of the larger side passes; one that ran off to an
        // affine camera does not.
        let mut model = ring_model(1.0, 3.0);
        let camera = |f: f64| {
            Camera::new(
                CameraId(1),
                CameraModel::SimplePinhole,
                800,
                600,
                vec![f, 400.0, 300.0],
            )
            .unwrap()
        };
        model.cameras.insert(CameraId(1), camera(700.0));
        check_model(&model, &options).unwrap();
        model.cameras.insert(CameraId(1), camera(1.0e6));
        let error = check_model(&model, &options).unwrap_err();
        assert!(error.contains("focal is not determined"), "{error}");
        model.cameras.insert(CameraId(1), camera(50.0));
        assert!(check_model(&model, &options).is_err());

        let mut model = ring_model(1.0, 3.0);
        model.points.values_mut().next().unwrap().xyz.x = f64::NAN;
        let error = check_model(&model, &options).unwrap_err();
        assert!(error.contains("not finite"), "{error}");
    }

    #[test]
    fn normalization_centres_the_percentile_box_with_colmaps_extent() {
        // 11 centres on a line 0..10 along x, one far outlier the percentiles ignore.
        let mut centres: Vec<Point3<f64>> = (0..=10)
            .map(|i| Point3::new(i as f64, 1.0, 2.0 + 0.1 * i as f64))
            .collect();
        centres.push(Point3::new(1e6, 1.0, 1e6));
        let (origin, scale) = normalization(&centres, &SanityOptions::default()).unwrap();
        // 12 values: the 10th percentile is index round(1.1) = 1, the 90th index round(9.9) = 10.
        let low: Vector3<f64> = Vector3::new(1.0, 1.0, 2.1);
        let high: Vector3<f64> = Vector3::new(10.0, 1.0, 3.0);
        assert!((origin - 0.5 * (low + high)).norm() < 1e-12);
        assert!((scale - 10.0 / (high - low).norm()).abs() < 1e-12);
        assert!(normalization(&[Point3::origin(); 4], &SanityOptions::default()).is_none());
    }
}
