//! Cameras and sparse points seen from above and from the side, as SVG scatter plots.
//!
//! The SfM world frame has no set "up", so it is estimated: the mean of the cameras' image-up
//! directions (−y of each camera in the world; people hold cameras roughly upright). The
//! horizontal axes are the principal axes of the cameras' and points' horizontal positions, so
//! the top view shows the scene's long side left to right.

use std::fmt::Write;

use nalgebra::{Isometry3, Matrix2, Point3, Vector3};

use crate::mesh::report_html::escape;

/// One camera of the plot.
#[derive(Clone, Debug)]
pub struct PlotCamera {
    pub name: String,
    pub cam_from_world: Isometry3<f64>,
    pub held_out: bool,
}

/// The frame the plots are drawn in: world `up` and two horizontal axes, `(right, forward, up)`
/// right-handed.
#[derive(Clone, Copy, Debug)]
pub struct PlotFrame {
    pub right: Vector3<f64>,
    pub forward: Vector3<f64>,
    pub up: Vector3<f64>,
}

pub fn camera_centre(cam_from_world: &Isometry3<f64>) -> Vector3<f64> {
    cam_from_world.inverse().translation.vector
}

/// The plot frame of `cameras` and `points` (module docs).
pub fn plot_frame(cameras: &[PlotCamera], points: &[Vector3<f64>]) -> PlotFrame {
    let sum: Vector3<f64> = cameras
        .iter()
        .map(|c| c.cam_from_world.rotation.inverse() * Vector3::new(0.0, -1.0, 0.0))
        .sum();
    // Cameras that disagree on up (or none) leave the world's own −y, COLMAP's usual up.
    let up = sum
        .try_normalize(1e-9)
        .unwrap_or_else(|| Vector3::new(0.0, -1.0, 0.0));
    let helper = if up.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let a = up.cross(&helper).normalize();
    let b = up.cross(&a);
    let positions: Vec<Vector3<f64>> = cameras
        .iter()
        .map(|c| camera_centre(&c.cam_from_world))
        .chain(points.iter().copied())
        .collect();
    let n = positions.len().max(1) as f64;
    let mean: Vector3<f64> = positions.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix2::zeros();
    for p in &positions {
        let d = p - mean;
        let v = nalgebra::Vector2::new(d.dot(&a), d.dot(&b));
        cov += v * v.transpose() / n;
    }
    let eig = cov.symmetric_eigen();
    let k = if eig.eigenvalues[0] >= eig.eigenvalues[1] {
        0
    } else {
        1
    };
    let e = eig.eigenvectors.column(k);
    let right = (a * e[0] + b * e[1]).try_normalize(1e-12).unwrap_or(a);
    PlotFrame {
        right,
        forward: up.cross(&right),
        up,
    }
}

/// Which plane a view shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewPlane {
    /// Looking down: x = right, y = forward.
    Top,
    /// Looking along forward: x = right, y = up.
    Side,
}

impl PlotFrame {
    /// 2D coordinates of `p` in `plane` (y up).
    pub fn project(&self, plane: ViewPlane, p: &Vector3<f64>) -> (f64, f64) {
        let y_axis = match plane {
            ViewPlane::Top => self.forward,
            ViewPlane::Side => self.up,
        };
        (p.dot(&self.right), p.dot(&y_axis))
    }
}

/// The `q`-quantile of `values` (sorted in place), 0 when empty.
fn quantile(values: &mut [f64], q: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    let k = ((values.len().saturating_sub(1)) as f64 * q).round() as usize;
    values.get(k).copied().unwrap_or(0.0)
}

/// The scatter plot of `cameras` (dots with a tick along the viewing direction; held-out ones
/// orange) and at most `max_points` of `points` (in their colours) in `plane`. The plotted
/// extent holds every camera and the central 96% of the points, so far outliers do not shrink
/// the scene to a dot.
pub fn scene_svg(
    title: &str,
    frame: &PlotFrame,
    plane: ViewPlane,
    cameras: &[PlotCamera],
    points: &[(Vector3<f64>, [u8; 3])],
    max_points: usize,
) -> String {
    let size = 360.0;
    /// A camera in the plane: centre, viewing direction, held out, name.
    type Glyph<'a> = ((f64, f64), (f64, f64), bool, &'a str);
    let cams: Vec<Glyph<'_>> = cameras
        .iter()
        .map(|c| {
            let centre = camera_centre(&c.cam_from_world);
            let look = c.cam_from_world.inverse() * Point3::new(0.0, 0.0, 1.0);
            let (x, y) = frame.project(plane, &centre);
            let (lx, ly) = frame.project(plane, &look.coords);
            ((x, y), (lx - x, ly - y), c.held_out, c.name.as_str())
        })
        .collect();
    let pts: Vec<((f64, f64), [u8; 3])> = super::data::spread(points.len(), max_points)
        .into_iter()
        .map(|i| (frame.project(plane, &points[i].0), points[i].1))
        .collect();
    let mut xs: Vec<f64> = pts.iter().map(|p| p.0 .0).collect();
    let mut ys: Vec<f64> = pts.iter().map(|p| p.0 .1).collect();
    let (mut x_lo, mut x_hi) = (quantile(&mut xs, 0.02), quantile(&mut xs, 0.98));
    let (mut y_lo, mut y_hi) = (quantile(&mut ys, 0.02), quantile(&mut ys, 0.98));
    if pts.is_empty() {
        (x_lo, x_hi, y_lo, y_hi) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
    }
    for ((x, y), ..) in &cams {
        (x_lo, x_hi, y_lo, y_hi) = (x_lo.min(*x), x_hi.max(*x), y_lo.min(*y), y_hi.max(*y));
    }
    let extent = (x_hi - x_lo).max(y_hi - y_lo).max(1e-9);
    let (mx, my) = (0.5 * (x_lo + x_hi), 0.5 * (y_lo + y_hi));
    let scale = 0.9 * size / extent;
    let sx = |x: f64| 0.5 * size + scale * (x - mx);
    let sy = |y: f64| 0.5 * size + 18.0 - scale * (y - my);
    let inside = |x: f64, y: f64| (0.0..=size).contains(&x) && (18.0..=size + 36.0).contains(&y);
    let mut s = String::new();
    let _ = write!(
        s,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{h}" viewBox="0 0 {size} {h}" font-family="sans-serif" font-size="11"><rect width="{size}" height="{h}" fill="#fafafa"/><text x="{c}" y="14" text-anchor="middle" font-size="13">{t}</text>"##,
        h = size + 36.0,
        c = size / 2.0,
        t = escape(title)
    );
    for ((x, y), [r, g, b]) in &pts {
        let (px, py) = (sx(*x), sy(*y));
        if inside(px, py) {
            let _ = write!(
                s,
                r#"<circle cx="{px:.1}" cy="{py:.1}" r="1.3" fill="rgb({r},{g},{b})"/>"#
            );
        }
    }
    let tick = 0.06 * size;
    for ((x, y), (dx, dy), held_out, name) in &cams {
        let color = if *held_out { "#e07000" } else { "#1f4fbf" };
        let (px, py) = (sx(*x), sy(*y));
        let len = (dx * dx + dy * dy).sqrt().max(1e-12);
        let _ = write!(
            s,
            r#"<line x1="{px:.1}" y1="{py:.1}" x2="{:.1}" y2="{:.1}" stroke="{color}" stroke-width="1.5"/><circle cx="{px:.1}" cy="{py:.1}" r="3" fill="{color}"><title>{}</title></circle>"#,
            px + tick * dx / len,
            py - tick * dy / len,
            escape(name)
        );
    }
    s.push_str("</svg>");
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Translation3, UnitQuaternion};

    /// A ring of cameras at height 0 around the origin in a world whose up is +z, each looking
    /// at the origin with its image up along +z.
    fn ring(n: usize, radius_x: f64, radius_y: f64) -> Vec<PlotCamera> {
        (0..n)
            .map(|k| {
                let a = k as f64 / n as f64 * std::f64::consts::TAU;
                let centre = Vector3::new(radius_x * a.cos(), radius_y * a.sin(), 0.0);
                let z = (-centre).normalize(); // camera forward
                let y = -Vector3::z(); // camera y points down the image
                let x = y.cross(&z);
                let world_from_cam = Rotation3::from_basis_unchecked(&[x, y, z]);
                let rot = UnitQuaternion::from_rotation_matrix(&world_from_cam.inverse());
                let cam_from_world =
                    Isometry3::from_parts(Translation3::from(-(rot * centre)), rot);
                PlotCamera {
                    name: format!("{k}"),
                    cam_from_world,
                    held_out: k % 8 == 0,
                }
            })
            .collect()
    }

    #[test]
    fn frame_finds_up_and_the_long_horizontal_axis() {
        let cams = ring(16, 4.0, 1.0);
        let c4 = camera_centre(&cams[8].cam_from_world);
        assert!(
            (c4 - Vector3::new(-4.0, 0.0, 0.0)).norm() < 1e-9,
            "centre {c4:?}"
        );
        let f = plot_frame(&cams, &[]);
        assert!((f.up - Vector3::z()).norm() < 1e-9, "up {:?}", f.up);
        assert!(
            f.right.x.abs() > 1.0 - 1e-9,
            "long axis is x: {:?}",
            f.right
        );
        assert!(
            (f.right.cross(&f.forward) - f.up).norm() < 1e-9,
            "right-handed"
        );
        let p = Vector3::new(1.0, 2.0, 3.0);
        let (tx, ty) = f.project(ViewPlane::Top, &p);
        let (sx, sy) = f.project(ViewPlane::Side, &p);
        assert!((tx.abs() - 1.0).abs() < 1e-9 && (ty.abs() - 2.0).abs() < 1e-9);
        assert!((sx - tx).abs() < 1e-12 && (sy - 3.0).abs() < 1e-9);
    }

    #[test]
    fn svg_draws_every_camera_and_caps_points() {
        let cams = ring(8, 2.0, 2.0);
        let points: Vec<(Vector3<f64>, [u8; 3])> = (0..500)
            .map(|i| {
                (
                    Vector3::new((i % 10) as f64 * 0.1, (i / 10) as f64 * 0.02, 0.0),
                    [9, 8, 7],
                )
            })
            .collect();
        let f = plot_frame(&cams, &[]);
        let svg = scene_svg("top", &f, ViewPlane::Top, &cams, &points, 100);
        assert_eq!(svg.matches("<line").count(), 8);
        assert_eq!(
            svg.matches("#e07000").count(),
            2,
            "one held-out camera: tick and dot"
        );
        let dots = svg.matches("rgb(9,8,7)").count();
        assert!(dots > 90 && dots <= 100, "{dots} point dots");
    }
}
