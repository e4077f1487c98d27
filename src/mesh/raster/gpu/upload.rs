//! CPU-side conveniences for tests and benchmarks: a mesh uploaded from f64 positions, and
//! forward / backward calls that read their results back.

use nalgebra::Isometry3;

use super::{
    BackwardOptions, MeshBuffers, MeshCotangents, MeshImagesGpu, MeshRasterKernels, MeshView,
    Visibility,
};
use crate::gpu::GpuContext;
use crate::mesh::raster::{check_mesh, MeshRasterError, MeshRasterOptions, Pinhole};

/// A mesh uploaded from the CPU (positions narrowed to f32), for tests and benchmarks.
pub struct UploadedMesh {
    pub positions_world: wgpu::Buffer,
    pub faces: wgpu::Buffer,
    pub num_vertices: usize,
    pub num_faces: usize,
}

impl UploadedMesh {
    /// Checks the mesh (finite vertices, faces in range) and uploads it.
    pub fn new(
        ctx: &GpuContext,
        positions_world: &[[f64; 3]],
        faces: &[[u32; 3]],
    ) -> Result<Self, MeshRasterError> {
        check_mesh(positions_world, faces)?;
        let flat: Vec<f32> = positions_world
            .as_flattened()
            .iter()
            .map(|&v| v as f32)
            .collect();
        Ok(Self {
            positions_world: ctx.storage_buffer_from_slice(
                "mesh positions",
                &flat,
                wgpu::BufferUsages::empty(),
            ),
            faces: ctx.storage_buffer_from_slice(
                "mesh faces",
                faces.as_flattened(),
                wgpu::BufferUsages::empty(),
            ),
            num_vertices: positions_world.len(),
            num_faces: faces.len(),
        })
    }

    pub fn buffers(&self) -> MeshBuffers<'_> {
        MeshBuffers {
            positions_world: &self.positions_world,
            faces: &self.faces,
            num_vertices: self.num_vertices,
            num_faces: self.num_faces,
        }
    }
}

/// Test convenience: upload, forward, read back (one sync).
pub fn rasterize_on_gpu(
    ctx: &GpuContext,
    kernels: &MeshRasterKernels,
    mesh: &UploadedMesh,
    camera: &Pinhole,
    cam_from_world: &Isometry3<f64>,
    options: &MeshRasterOptions,
    visibility: Visibility,
) -> Result<MeshImagesGpu, MeshRasterError> {
    let mut frame = kernels.frame(ctx);
    let mut encoder = ctx.encoder("mesh_raster forward");
    kernels.encode_forward(
        ctx,
        &mut encoder,
        &mut frame,
        mesh.buffers(),
        MeshView {
            camera,
            cam_from_world,
            options,
        },
        visibility,
    )?;
    kernels.read_images(ctx, encoder, &frame)
}

/// Test convenience: forward, backward with the given per-pixel cotangents, read the forward's
/// images and the world-frame vertex gradients back (one sync).
#[allow(clippy::too_many_arguments)]
pub fn rasterize_backward_on_gpu(
    ctx: &GpuContext,
    kernels: &MeshRasterKernels,
    mesh: &UploadedMesh,
    camera: &Pinhole,
    cam_from_world: &Isometry3<f64>,
    options: &MeshRasterOptions,
    grad_depth: &[f32],
    grad_normal: &[[f32; 3]],
    variant: BackwardOptions,
) -> Result<(MeshImagesGpu, Vec<[f32; 3]>), MeshRasterError> {
    let pixels = camera.width * camera.height;
    for (what, got) in [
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
    let mut frame = kernels.frame(ctx);
    let mut encoder = ctx.encoder("mesh_raster backward");
    kernels.encode_forward(
        ctx,
        &mut encoder,
        &mut frame,
        mesh.buffers(),
        MeshView {
            camera,
            cam_from_world,
            options,
        },
        Visibility::best_for(ctx),
    )?;
    let normal4: Vec<[f32; 4]> = grad_normal
        .iter()
        .map(|g| [g[0], g[1], g[2], 0.0])
        .collect();
    let upload = |label, data: &[f32]| {
        ctx.storage_buffer_from_slice(label, data, wgpu::BufferUsages::empty())
    };
    let depth = upload("mesh cotangent depth", grad_depth);
    let normal = upload("mesh cotangent normal", normal4.as_flattened());
    let grads = ctx.storage_buffer_zeroed(
        "mesh vertex grads",
        12 * mesh.num_vertices as u64,
        wgpu::BufferUsages::empty(),
    );
    kernels.encode_backward(
        ctx,
        &mut encoder,
        &frame,
        mesh.buffers(),
        MeshCotangents {
            depth: &depth,
            normal: &normal,
        },
        &grads,
        variant,
    )?;
    let extra = [(&grads, 3 * mesh.num_vertices as u64)];
    let (images, mut reads) = MeshRasterKernels::read_with(ctx, encoder, &frame, &extra)?;
    let grads = reads.pop().unwrap_or_default();
    Ok((
        images,
        grads
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]].map(f32::from_bits))
            .collect(),
    ))
}
