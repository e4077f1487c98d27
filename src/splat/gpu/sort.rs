//! Stable LSD radix sort of `u32` keys with `u32` payloads on the GPU (shaders/radix_sort.wgsl).
//!
//! 4-bit digits, so a sort of keys that use `key_bits` low bits runs `ceil(key_bits / 4)` passes
//! (tile ids of a 64×48 image: 4 bits, one pass; f32 depths: 8 passes). Each pass is a histogram
//! per 2048-key block, an exclusive scan of the digit-major histogram ([`PrefixSum`]) and a
//! stable scatter; keys and payloads ping-pong between two buffer pairs and end in pair 0. Only
//! encodes: a sort costs no CPU↔GPU sync. Portable: no subgroups, 8.6 KiB of workgroup memory.

use wgpu::util::DeviceExt;

use super::error::SplatGpuError;
use crate::gpu::{GpuContext, PrefixSum, PrefixSumScratch, ScanVariant};

const RADIX_WGSL: &str = include_str!("../../../shaders/radix_sort.wgsl");
/// Keys per workgroup block; must match `BLOCK` in shaders/radix_sort.wgsl.
pub const SORT_BLOCK: u32 = 2048;
/// Bits per pass; must match `RADIX` = 2^bits in the shader.
pub const DIGIT_BITS: u32 = 4;
const RADIX: u32 = 1 << DIGIT_BITS;

/// The sort's pipelines, created once per context.
pub struct RadixSort {
    histogram: wgpu::ComputePipeline,
    scatter: wgpu::ComputePipeline,
    scan: PrefixSum,
}

/// Ping-pong key/value buffers and scan scratch for sorts of up to `capacity` elements.
pub struct RadixSortBuffers {
    capacity: u32,
    /// `keys[0]`/`values[0]` hold the input before and the sorted result after [`RadixSort::encode`].
    pub keys: [wgpu::Buffer; 2],
    pub values: [wgpu::Buffer; 2],
    hist: wgpu::Buffer,
    scratch: PrefixSumScratch,
}

impl RadixSortBuffers {
    pub fn capacity(&self) -> u32 {
        self.capacity
    }

    /// Bytes of GPU buffers held (ping-pong keys and values, histogram, scan scratch).
    pub fn allocated_bytes(&self) -> u64 {
        let pairs: u64 = self.keys.iter().chain(&self.values).map(|b| b.size()).sum();
        pairs + self.hist.size() + self.scratch.allocated_bytes()
    }
}

/// Passes needed for keys below `2^key_bits`.
pub fn num_passes(key_bits: u32) -> u32 {
    key_bits.min(32).div_ceil(DIGIT_BITS)
}

/// Bits needed to represent every key `≤ max_key` (0 for `max_key == 0`).
pub fn bits_for(max_key: u32) -> u32 {
    32 - max_key.leading_zeros()
}

impl RadixSort {
    pub fn new(ctx: &GpuContext) -> Result<Self, SplatGpuError> {
        let module = ctx.shader_module("radix_sort", RADIX_WGSL)?;
        let pipeline = |entry| ctx.compute_pipeline_from_module("radix_sort", &module, entry);
        Ok(Self {
            histogram: pipeline("histogram")?,
            scatter: pipeline("scatter")?,
            scan: PrefixSum::with_variant(ctx, ScanVariant::best_for(ctx))?,
        })
    }

    /// Buffers for sorts of up to `capacity` elements (at least one element is allocated).
    pub fn buffers(&self, ctx: &GpuContext, capacity: u32) -> RadixSortBuffers {
        let bytes = u64::from(capacity.max(1)) * 4;
        let buffer = |label| ctx.storage_buffer_zeroed(label, bytes, wgpu::BufferUsages::empty());
        let hist_len = RADIX * capacity.div_ceil(SORT_BLOCK).max(1);
        RadixSortBuffers {
            capacity,
            keys: [buffer("radix keys 0"), buffer("radix keys 1")],
            values: [buffer("radix values 0"), buffer("radix values 1")],
            hist: ctx.storage_buffer_zeroed(
                "radix histogram",
                u64::from(hist_len) * 4,
                wgpu::BufferUsages::empty(),
            ),
            scratch: self.scan.scratch(ctx, hist_len),
        }
    }

    /// Encode a stable sort of the first `len` pairs of `buffers.keys[0]`/`values[0]` by the low
    /// `key_bits` bits of the keys (higher bits must be zero), in place.
    pub fn encode(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        buffers: &RadixSortBuffers,
        len: u32,
        key_bits: u32,
    ) -> Result<(), SplatGpuError> {
        if len > buffers.capacity {
            return Err(SplatGpuError::TooLarge {
                what: "radix sort length (buffer capacity)",
                got: len.into(),
                limit: buffers.capacity.into(),
            });
        }
        let passes = num_passes(key_bits);
        if len <= 1 || passes == 0 {
            return Ok(());
        }
        let num_blocks = len.div_ceil(SORT_BLOCK);
        let max_blocks = ctx.limits().max_compute_workgroups_per_dimension;
        if num_blocks > max_blocks {
            return Err(SplatGpuError::TooLarge {
                what: "radix sort blocks of 2048 keys",
                got: num_blocks.into(),
                limit: max_blocks.into(),
            });
        }
        let device = ctx.device();
        let hist_len = RADIX * num_blocks;
        for pass in 0..passes {
            let (src, dst) = ((pass % 2) as usize, ((pass + 1) % 2) as usize);
            let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("radix params"),
                contents: bytemuck::cast_slice(&[len, num_blocks, pass * DIGIT_BITS, 0]),
                usage: wgpu::BufferUsages::STORAGE,
            });
            let entries = [
                (0, &buffers.keys[src]),
                (1, &buffers.values[src]),
                (2, &buffers.keys[dst]),
                (3, &buffers.values[dst]),
                (4, &buffers.hist),
                (5, &params),
            ];
            let bind = |pipeline: &wgpu::ComputePipeline, used: &[u32]| {
                let entries: Vec<_> = entries
                    .iter()
                    .filter(|(b, _)| used.contains(b))
                    .map(|&(binding, buffer)| wgpu::BindGroupEntry {
                        binding,
                        resource: buffer.as_entire_binding(),
                    })
                    .collect();
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("radix sort"),
                    layout: &pipeline.get_bind_group_layout(0),
                    entries: &entries,
                })
            };
            {
                let group = bind(&self.histogram, &[0, 4, 5]);
                let mut cpass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("radix histogram"),
                    timestamp_writes: None,
                });
                cpass.set_pipeline(&self.histogram);
                cpass.set_bind_group(0, &group, &[]);
                cpass.dispatch_workgroups(num_blocks, 1, 1);
            }
            self.scan.scan_exclusive(
                ctx,
                encoder,
                &buffers.hist,
                &buffers.hist,
                hist_len,
                &buffers.scratch,
            )?;
            {
                let group = bind(&self.scatter, &[0, 1, 2, 3, 4, 5]);
                let mut cpass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("radix scatter"),
                    timestamp_writes: None,
                });
                cpass.set_pipeline(&self.scatter);
                cpass.set_bind_group(0, &group, &[]);
                cpass.dispatch_workgroups(num_blocks, 1, 1);
            }
        }
        if passes % 2 == 1 {
            let bytes = u64::from(len) * 4;
            encoder.copy_buffer_to_buffer(&buffers.keys[1], 0, &buffers.keys[0], 0, bytes);
            encoder.copy_buffer_to_buffer(&buffers.values[1], 0, &buffers.values[0], 0, bytes);
        }
        Ok(())
    }

    /// Upload, sort by the low `key_bits` bits, read back (one sync). For tests and tools.
    pub fn sort_vec(
        &self,
        ctx: &GpuContext,
        keys: &[u32],
        values: &[u32],
        key_bits: u32,
    ) -> Result<(Vec<u32>, Vec<u32>), SplatGpuError> {
        if keys.len() != values.len() {
            return Err(SplatGpuError::Shape {
                what: "radix sort values",
                got: values.len(),
                expected: keys.len(),
            });
        }
        let len = u32::try_from(keys.len()).map_err(|_| SplatGpuError::TooLarge {
            what: "radix sort length",
            got: keys.len() as u64,
            limit: u32::MAX.into(),
        })?;
        let buffers = self.buffers(ctx, len);
        if len > 0 {
            ctx.queue()
                .write_buffer(&buffers.keys[0], 0, bytemuck::cast_slice(keys));
            ctx.queue()
                .write_buffer(&buffers.values[0], 0, bytemuck::cast_slice(values));
        }
        let mut encoder = ctx.encoder("radix sort");
        self.encode(ctx, &mut encoder, &buffers, len, key_bits)?;
        let n = u64::from(len);
        let mut reads =
            ctx.submit_and_read::<u32>(encoder, &[(&buffers.keys[0], n), (&buffers.values[0], n)])?;
        let values = reads.pop().unwrap_or_default();
        let keys = reads.pop().unwrap_or_default();
        Ok((keys, values))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_cover_key_bits() {
        assert_eq!(num_passes(0), 0);
        assert_eq!(num_passes(1), 1);
        assert_eq!(num_passes(4), 1);
        assert_eq!(num_passes(5), 2);
        assert_eq!(num_passes(32), 8);
        assert_eq!(bits_for(0), 0);
        assert_eq!(bits_for(1), 1);
        assert_eq!(bits_for(15), 4);
        assert_eq!(bits_for(16), 5);
        assert_eq!(bits_for(u32::MAX), 32);
    }
}
