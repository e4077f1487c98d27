//! `dst[i] += src[i]` on the GPU ([`AddAssign`]): how gradients computed on the CPU (the mesh
//! phase's pivot and SDF gradients) join a gradient buffer inside the step's one submit.

use super::{buffer_entry, workgroup_grid, GpuContext, GpuError};

const WGSL: &str = include_str!("../../shaders/add_assign.wgsl");
const WORKGROUP: u32 = 256;

/// The kernel, created once per context.
pub struct AddAssign {
    pipeline: wgpu::ComputePipeline,
}

impl AddAssign {
    pub fn new(ctx: &GpuContext) -> Result<Self, GpuError> {
        let module = ctx.shader_module("add_assign", WGSL)?;
        Ok(Self {
            pipeline: ctx.compute_pipeline_from_module("add_assign", &module, "add_assign")?,
        })
    }

    /// Uploads `values` and encodes `dst[i] += values[i]` for every `i < values.len()`.
    /// Nothing runs until `encoder` is submitted; the upload is part of that submit.
    pub fn encode(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        dst: &wgpu::Buffer,
        values: &[f32],
    ) -> Result<(), GpuError> {
        if values.is_empty() {
            return Ok(());
        }
        if dst.size() < 4 * values.len() as u64 {
            return Err(GpuError::Buffer(format!(
                "add_assign: {} values into a buffer of {} bytes",
                values.len(),
                dst.size()
            )));
        }
        let none = wgpu::BufferUsages::empty();
        let n = ctx.storage_buffer_from_slice("add_assign n", &[values.len() as u32], none);
        let src = ctx.storage_buffer_from_slice("add_assign src", values, none);
        let group = ctx.device().create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("add_assign"),
            layout: &self.pipeline.get_bind_group_layout(0),
            entries: &[
                buffer_entry(0, &n),
                buffer_entry(1, dst),
                buffer_entry(2, &src),
            ],
        });
        let groups = (values.len() as u32).div_ceil(WORKGROUP);
        let (x, y) = workgroup_grid(groups, ctx.limits().max_compute_workgroups_per_dimension);
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("add_assign"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &group, &[]);
        pass.dispatch_workgroups(x, y, 1);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adds_into_the_buffer_and_leaves_the_tail() {
        let Ok(ctx) = GpuContext::new() else {
            eprintln!("skipped: no wgpu adapter");
            return;
        };
        let kernel = AddAssign::new(&ctx).unwrap();
        let start: Vec<f32> = (0..700).map(|i| i as f32).collect();
        let dst = ctx.storage_buffer_from_slice("dst", &start, wgpu::BufferUsages::empty());
        let add: Vec<f32> = (0..600).map(|i| 0.5 * i as f32).collect();
        let mut encoder = ctx.encoder("add");
        kernel.encode(&ctx, &mut encoder, &dst, &add).unwrap();
        kernel.encode(&ctx, &mut encoder, &dst, &add[..10]).unwrap();
        let got = ctx.submit_and_read::<f32>(encoder, &[(&dst, 700)]).unwrap();
        for (i, &g) in got[0].iter().enumerate() {
            let want = i as f32
                + if i < 600 { 0.5 * i as f32 } else { 0.0 }
                + if i < 10 { 0.5 * i as f32 } else { 0.0 };
            assert_eq!(g, want, "element {i}");
        }
        let too_long = vec![1.0; 701];
        let err = kernel.encode(&ctx, &mut ctx.encoder("x"), &dst, &too_long);
        assert!(err.is_err());
    }
}
