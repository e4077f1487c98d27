//! Mesh novel-view synthesis (MILo's mesh-NVS): the vertex-coloured mesh rendered from the
//! held-out cameras of a training run, its PSNR against the held-out photos. A mesh that is
//! both accurate and well coloured renders like the photos; floaters, holes and smeared
//! colours all cost PSNR.
//!
//! Rendering: the f64 reference rasterizer ([`crate::mesh::raster::rasterize`]) gives the
//! visible face per pixel; its colour is the perspective-correct barycentric interpolation of
//! the face's vertex colours at the pixel-centre ray (the rasterizer's edge functions); pixels
//! no face covers show the run's background.

use std::path::Path;

use serde::Serialize;

use crate::mesh::raster::reference::{edge_functions, face_corners, pixel_ray, vertices_cam};
use crate::mesh::raster::{rasterize, MeshRasterOptions, NO_TRIANGLE};
use crate::mesh::TriMesh;
use crate::splat::camera::Pinhole;

/// The mesh-NVS of one held-out view.
#[derive(Clone, Debug, Serialize)]
pub struct MeshNvsView {
    pub name: String,
    pub psnr: f64,
    /// Fraction of pixels the mesh covers.
    pub coverage: f64,
}

/// Mesh-NVS over a run's held-out views.
#[derive(Clone, Debug, Serialize)]
pub struct MeshNvsReport {
    pub mean_psnr: f64,
    pub views: Vec<MeshNvsView>,
}

#[derive(Debug, thiserror::Error)]
pub enum MeshNvsError {
    #[error("{0}: the mesh has no vertex colours (mesh-NVS renders them)")]
    NoColours(String),
    #[error(transparent)]
    RunDir(#[from] crate::surface::run_dir::RunDirError),
    #[error(transparent)]
    Views(#[from] crate::train::views::ViewError),
    #[error(transparent)]
    Split(#[from] crate::train::split::SplitError),
    #[error(transparent)]
    Raster(#[from] crate::mesh::raster::MeshRasterError),
    #[error(transparent)]
    Psnr(#[from] crate::train::TrainError),
    #[error("{}: no held-out view (the run's split holds none out)", .0.display())]
    NoHeldOut(std::path::PathBuf),
}

/// The mesh's colours seen from `cam_from_world` through `camera`, `background` where no face
/// covers a pixel (module docs).
pub fn render_colours(
    mesh: &TriMesh,
    colours: &[[f64; 3]],
    camera: &Pinhole,
    cam_from_world: &nalgebra::Isometry3<f64>,
    background: [f64; 3],
) -> Result<(Vec<[f64; 3]>, usize), crate::mesh::raster::MeshRasterError> {
    let options = MeshRasterOptions::default();
    let raster = rasterize(
        &mesh.positions,
        &mesh.faces,
        camera,
        cam_from_world,
        &options,
    )?;
    let vertices = vertices_cam(&mesh.positions, cam_from_world);
    let mut covered = 0;
    let image = raster
        .triangle
        .iter()
        .enumerate()
        .map(|(p, &face)| {
            if face == NO_TRIANGLE {
                return background;
            }
            covered += 1;
            let f = &mesh.faces[face as usize];
            let ray = pixel_ray(camera, p % camera.width, p / camera.width);
            let a = edge_functions(&face_corners(&vertices, f), &ray);
            let sum = a[0] + a[1] + a[2];
            let mut c = [0.0; 3];
            for (k, &v) in f.iter().enumerate() {
                let b = if sum != 0.0 { a[k] / sum } else { 1.0 / 3.0 };
                for (ch, value) in c.iter_mut().zip(colours[v as usize]) {
                    *ch += b * value;
                }
            }
            c.map(|v| v.clamp(0.0, 1.0))
        })
        .collect();
    Ok((image, covered))
}

/// Mesh-NVS of `mesh` on the held-out views of the training run in `run_dir`, whose photos are
/// in `images` (the run's downscale, background and split from its config.toml).
pub fn mesh_nvs(
    mesh: &TriMesh,
    run_dir: &Path,
    images: &Path,
) -> Result<MeshNvsReport, MeshNvsError> {
    let colours = mesh
        .colors
        .as_ref()
        .ok_or_else(|| MeshNvsError::NoColours("the mesh".into()))?;
    // The run's config (split, downscale, background) and refined model; not its splats.
    let config = crate::train::config::TrainConfig::read(&run_dir.join("config.toml"))
        .map_err(crate::surface::run_dir::RunDirError::from)?;
    let model = crate::io::colmap_model::read_model(run_dir.join("sparse"))
        .map_err(crate::surface::run_dir::RunDirError::from)?;
    let views = crate::train::views::load_views(
        &crate::train::views::pinhole_model(&model),
        images,
        &config.views,
    )?;
    let names: Vec<&str> = views.iter().map(|v| v.name.as_str()).collect();
    let split = crate::train::split::Split::by_name(&names, &config.train.split)?;
    if split.test.is_empty() {
        return Err(MeshNvsError::NoHeldOut(run_dir.to_path_buf()));
    }
    let background = config.views.background.map(f64::from);
    let mut out = Vec::new();
    for &v in &split.test {
        let view = &views[v];
        let (image, covered) = render_colours(
            mesh,
            colours,
            &view.camera,
            &view.cam_from_world,
            background,
        )?;
        let target: Vec<[f64; 3]> = view
            .target
            .iter()
            .map(|p| [p[0], p[1], p[2]].map(f64::from))
            .collect();
        let (w, h) = (view.camera.width, view.camera.height);
        out.push(MeshNvsView {
            name: view.name.clone(),
            psnr: crate::train::loss::psnr(&image, &target, w, h)?,
            coverage: covered as f64 / (w * h).max(1) as f64,
        });
    }
    let mean_psnr = out.iter().map(|v| v.psnr).sum::<f64>() / out.len() as f64;
    Ok(MeshNvsReport {
        mean_psnr,
        views: out,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Isometry3;

    #[test]
    fn a_coloured_quad_renders_its_colours_and_the_background() {
        // A quad at z = 2 filling the middle of an 8×8 view, red on the left corners, blue
        // on the right ones.
        let mesh = TriMesh {
            positions: vec![
                [-0.5, -0.5, 2.0],
                [0.5, -0.5, 2.0],
                [0.5, 0.5, 2.0],
                [-0.5, 0.5, 2.0],
            ],
            faces: vec![[0, 1, 2], [0, 2, 3]],
            ..Default::default()
        };
        let colours = [
            [1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0],
        ];
        let camera = Pinhole {
            fx: 8.0,
            fy: 8.0,
            cx: 4.0,
            cy: 4.0,
            width: 8,
            height: 8,
        };
        let (image, covered) =
            render_colours(&mesh, &colours, &camera, &Isometry3::identity(), [1.0; 3]).unwrap();
        assert_eq!(covered, 16, "the quad spans 4×4 pixels");
        assert_eq!(image[0], [1.0; 3], "a corner pixel shows the background");
        let left = image[3 * 8 + 2];
        let right = image[3 * 8 + 5];
        assert!(left[0] > 0.6 && left[2] < 0.4, "{left:?}");
        assert!(right[2] > 0.6 && right[0] < 0.4, "{right:?}");
        for p in [left, right] {
            assert!(
                (p[0] + p[2] - 1.0).abs() < 1e-9 && p[1] == 0.0,
                "a convex mix: {p:?}"
            );
        }
    }
}
