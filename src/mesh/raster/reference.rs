//! The f64 CPU mesh rasterizer and its backward: the ground truth of the GPU kernels
//! ([`super::gpu`]). The per-pixel rule and the gradient formulas are in the module docs of
//! [`super`]; plain loops, one triangle at a time over its pixel box.
//!
//! The backward here differentiates `z = D/S` with `D = det[p0, p1, p2] = n·p0` and
//! `S = n·r` term by term (`∂D/∂p0 = p1 × p2`, `∂S/∂p0 = r × (p2 − p1)`, and cyclically),
//! while the GPU uses the barycentric form `∂z/∂p_k = b_k·n/S`: the two derivations check each
//! other in the GPU tests, and finite differences check this one.

use nalgebra::{Isometry3, Point3, Vector3};

use super::{check_inputs, MeshRasterError, MeshRasterOptions, Pinhole, NO_TRIANGLE};

/// Per-pixel rasterizer outputs, row-major (pixel `j·width + i`).
#[derive(Clone, Debug, PartialEq)]
pub struct RasterOutput {
    pub width: usize,
    pub height: usize,
    /// Index of the visible face, [`NO_TRIANGLE`] where none.
    pub triangle: Vec<u32>,
    /// View depth (camera-frame z) of the hit; 0 where none.
    pub depth: Vec<f64>,
    /// Unit face normal, camera frame, in the face's winding; 0 where none.
    pub normal: Vec<[f64; 3]>,
}

impl RasterOutput {
    fn empty(width: usize, height: usize) -> Self {
        let n = width * height;
        Self {
            width,
            height,
            triangle: vec![NO_TRIANGLE; n],
            depth: vec![0.0; n],
            normal: vec![[0.0; 3]; n],
        }
    }

    /// Whether pixel `p` shows a triangle.
    pub fn is_hit(&self, p: usize) -> bool {
        self.triangle[p] != NO_TRIANGLE
    }
}

/// A ray–triangle hit: view depth and perspective-correct barycentrics (sum 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub depth: f64,
    pub barycentric: [f64; 3],
}

/// The camera-frame ray through the centre of pixel `(i, j)`, z component 1.
pub fn pixel_ray(camera: &Pinhole, i: usize, j: usize) -> Vector3<f64> {
    Vector3::new(
        (i as f64 + 0.5 - camera.cx) / camera.fx,
        (j as f64 + 0.5 - camera.cy) / camera.fy,
        1.0,
    )
}

/// Vertex positions in the camera frame.
pub fn vertices_cam(
    positions_world: &[[f64; 3]],
    cam_from_world: &Isometry3<f64>,
) -> Vec<Vector3<f64>> {
    positions_world
        .iter()
        .map(|p| (cam_from_world * Point3::from(*p)).coords)
        .collect()
}

/// The three camera-frame corners of face `f`.
pub fn face_corners(vertices: &[Vector3<f64>], f: &[u32; 3]) -> [Vector3<f64>; 3] {
    f.map(|v| vertices[v as usize])
}

/// The edge functions `a_k = det[r, p_{k+1}, p_{k+2}]` (module docs of [`super`]).
pub fn edge_functions(tri: &[Vector3<f64>; 3], ray: &Vector3<f64>) -> [f64; 3] {
    let [p0, p1, p2] = tri;
    [
        ray.dot(&p1.cross(&(p2 - p1))),
        ray.dot(&p2.cross(&(p0 - p2))),
        ray.dot(&p0.cross(&(p1 - p0))),
    ]
}

/// The hit of `ray` with `tri` if the ray's line passes through it at `near < z < far`.
pub fn ray_hit(
    tri: &[Vector3<f64>; 3],
    ray: &Vector3<f64>,
    options: &MeshRasterOptions,
) -> Option<Hit> {
    let a = edge_functions(tri, ray);
    let sum = a[0] + a[1] + a[2];
    let inside =
        (sum > 0.0 && a.iter().all(|&x| x >= 0.0)) || (sum < 0.0 && a.iter().all(|&x| x <= 0.0));
    if !inside {
        return None;
    }
    let n = (tri[1] - tri[0]).cross(&(tri[2] - tri[0]));
    let denominator = n.dot(ray);
    if denominator == 0.0 {
        return None;
    }
    let depth = n.dot(&tri[0]) / denominator;
    if !(depth > options.near && depth < options.far) {
        return None;
    }
    Some(Hit {
        depth,
        barycentric: a.map(|x| x / sum),
    })
}

/// Pixels whose centres lie within this many pixels of a triangle's projected box are tested
/// ([`pixel_box`]; the GPU's `BOX_SLACK`, which covers its f32 rounding).
pub const BOX_SLACK_PX: f64 = 0.05;

/// Inclusive pixel ranges `[i0, i1, j0, j1]` of the pixel centres within [`BOX_SLACK_PX`] of the
/// projected box of the part of `tri` beyond the near plane; `None` when that part is empty or
/// misses the image. The box only saves work: [`ray_hit`] decides every pixel in it.
pub fn pixel_box(tri: &[Vector3<f64>; 3], camera: &Pinhole, near: f64) -> Option<[usize; 4]> {
    if camera.width == 0 || camera.height == 0 {
        return None;
    }
    // Clip to z ≥ near (Sutherland–Hodgman against one plane: at most 4 points), then project.
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    let mut add = |p: Vector3<f64>| {
        let uv = [
            camera.fx * p.x / p.z + camera.cx,
            camera.fy * p.y / p.z + camera.cy,
        ];
        for k in 0..2 {
            lo[k] = lo[k].min(uv[k]);
            hi[k] = hi[k].max(uv[k]);
        }
    };
    for k in 0..3 {
        let (a, b) = (tri[k], tri[(k + 1) % 3]);
        if a.z >= near {
            add(a);
        }
        if (a.z >= near) != (b.z >= near) {
            let s = (near - a.z) / (b.z - a.z);
            let mut p = a + (b - a) * s;
            p.z = near;
            add(p);
        }
    }
    if lo[0] > hi[0] {
        return None;
    }
    let range = |lo: f64, hi: f64, size: usize| -> Option<[usize; 2]> {
        // Centres i + 0.5 in [lo − slack, hi + slack].
        let first = (lo - 0.5 - BOX_SLACK_PX).ceil().max(0.0);
        let last = (hi - 0.5 + BOX_SLACK_PX).floor().min(size as f64 - 1.0);
        (first <= last).then_some([first as usize, last as usize])
    };
    let [i0, i1] = range(lo[0], hi[0], camera.width)?;
    let [j0, j1] = range(lo[1], hi[1], camera.height)?;
    Some([i0, i1, j0, j1])
}

/// Unit face normal `n/|n|` (camera frame when the corners are).
fn unit_normal(tri: &[Vector3<f64>; 3]) -> Vector3<f64> {
    (tri[1] - tri[0]).cross(&(tri[2] - tri[0])).normalize()
}

fn write_hit(out: &mut RasterOutput, p: usize, face: u32, hit: &Hit, tri: &[Vector3<f64>; 3]) {
    let closer = hit.depth < out.depth[p] || (hit.depth == out.depth[p] && face < out.triangle[p]);
    if out.triangle[p] == NO_TRIANGLE || closer {
        out.triangle[p] = face;
        out.depth[p] = hit.depth;
        let n = unit_normal(tri);
        out.normal[p] = [n.x, n.y, n.z];
    }
}

fn degenerate(tri: &[Vector3<f64>; 3]) -> bool {
    (tri[1] - tri[0]).cross(&(tri[2] - tri[0])).norm_squared() == 0.0
}

/// Forward: the visible triangle, view depth and camera-frame face normal of every pixel.
pub fn rasterize(
    positions_world: &[[f64; 3]],
    faces: &[[u32; 3]],
    camera: &Pinhole,
    cam_from_world: &Isometry3<f64>,
    options: &MeshRasterOptions,
) -> Result<RasterOutput, MeshRasterError> {
    check_inputs(positions_world, faces, camera, options)?;
    let vertices = vertices_cam(positions_world, cam_from_world);
    let mut out = RasterOutput::empty(camera.width, camera.height);
    for (face, f) in faces.iter().enumerate() {
        let tri = face_corners(&vertices, f);
        if degenerate(&tri) {
            continue;
        }
        let Some([i0, i1, j0, j1]) = pixel_box(&tri, camera, options.near) else {
            continue;
        };
        for j in j0..=j1 {
            for i in i0..=i1 {
                if let Some(hit) = ray_hit(&tri, &pixel_ray(camera, i, j), options) {
                    write_hit(&mut out, j * camera.width + i, face as u32, &hit, &tri);
                }
            }
        }
    }
    Ok(out)
}

/// The same rule as [`rasterize`], every triangle tested at every pixel (no boxes): the oracle
/// of the box logic in tests.
pub fn rasterize_brute_force(
    positions_world: &[[f64; 3]],
    faces: &[[u32; 3]],
    camera: &Pinhole,
    cam_from_world: &Isometry3<f64>,
    options: &MeshRasterOptions,
) -> Result<RasterOutput, MeshRasterError> {
    check_inputs(positions_world, faces, camera, options)?;
    let vertices = vertices_cam(positions_world, cam_from_world);
    let mut out = RasterOutput::empty(camera.width, camera.height);
    for j in 0..camera.height {
        for i in 0..camera.width {
            let ray = pixel_ray(camera, i, j);
            for (face, f) in faces.iter().enumerate() {
                let tri = face_corners(&vertices, f);
                if degenerate(&tri) {
                    continue;
                }
                if let Some(hit) = ray_hit(&tri, &ray, options) {
                    write_hit(&mut out, j * camera.width + i, face as u32, &hit, &tri);
                }
            }
        }
    }
    Ok(out)
}

/// Camera-frame gradients of one pixel's `g_depth·z + g_normal·N` with respect to the three
/// corners of its triangle (visibility fixed). The depth is the D/S quotient of the module docs.
pub fn pixel_vjp(
    tri: &[Vector3<f64>; 3],
    ray: &Vector3<f64>,
    g_depth: f64,
    g_normal: &Vector3<f64>,
) -> [Vector3<f64>; 3] {
    let [p0, p1, p2] = *tri;
    let n = (p1 - p0).cross(&(p2 - p0));
    let s = n.dot(ray);
    let z = n.dot(&p0) / s;
    let d_det = [p1.cross(&p2), p2.cross(&p0), p0.cross(&p1)];
    let d_s = [
        ray.cross(&(p2 - p1)),
        ray.cross(&(p0 - p2)),
        ray.cross(&(p1 - p0)),
    ];
    let mut out = [0, 1, 2].map(|k| (d_det[k] - d_s[k] * z) * (g_depth / s));

    let length = n.norm();
    let unit = n / length;
    let g_n = (g_normal - unit * unit.dot(g_normal)) / length;
    let (e1, e2) = (p1 - p0, p2 - p0);
    let g_e1 = e2.cross(&g_n);
    let g_e2 = g_n.cross(&e1);
    out[0] -= g_e1 + g_e2;
    out[1] += g_e1;
    out[2] += g_e2;
    out
}

/// Backward: the world-frame gradient of `Σ_pixels g_depth·z + g_normal·N` with respect to every
/// vertex position, with each pixel's triangle taken from `forward` (visibility fixed, no
/// antialiasing; pixels without a triangle contribute nothing).
pub fn rasterize_backward(
    positions_world: &[[f64; 3]],
    faces: &[[u32; 3]],
    camera: &Pinhole,
    cam_from_world: &Isometry3<f64>,
    forward: &RasterOutput,
    grad_depth: &[f64],
    grad_normal: &[[f64; 3]],
) -> Result<Vec<[f64; 3]>, MeshRasterError> {
    let pixels = camera.width * camera.height;
    for (what, got) in [
        ("forward triangle ids", forward.triangle.len()),
        ("depth cotangents", grad_depth.len()),
        ("normal cotangents", grad_normal.len()),
    ] {
        if got != pixels {
            return Err(MeshRasterError::Shape {
                what,
                got,
                expected: pixels,
            });
        }
    }
    let vertices = vertices_cam(positions_world, cam_from_world);
    let mut grads_cam = vec![Vector3::zeros(); positions_world.len()];
    for j in 0..camera.height {
        for i in 0..camera.width {
            let p = j * camera.width + i;
            let face = forward.triangle[p];
            if face == NO_TRIANGLE {
                continue;
            }
            let f = faces
                .get(face as usize)
                .ok_or(MeshRasterError::TriangleId {
                    pixel: p,
                    triangle: face,
                    faces: faces.len(),
                })?;
            let tri = face_corners(&vertices, f);
            let g = pixel_vjp(
                &tri,
                &pixel_ray(camera, i, j),
                grad_depth[p],
                &Vector3::from(grad_normal[p]),
            );
            for k in 0..3 {
                grads_cam[f[k] as usize] += g[k];
            }
        }
    }
    let world_from_cam = cam_from_world.rotation.inverse();
    Ok(grads_cam
        .iter()
        .map(|g| {
            let w = world_from_cam * g;
            [w.x, w.y, w.z]
        })
        .collect())
}

#[cfg(test)]
mod tests;
