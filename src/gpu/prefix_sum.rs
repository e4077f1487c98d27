//! Exclusive prefix sum (scan) of `u32` on the GPU, for tile offsets and compaction.
//!
//! `out[i] = in[0] + … + in[i-1]` (so `out[0] = 0`) and `total = in[0] + … + in[len-1]`, all
//! **wrapping modulo 2^32**, exactly like `u32::wrapping_add` on the CPU. Callers that need
//! exact counts must keep their totals below 2^32.
//!
//! Multi-level: level 0 scans 2048-element blocks of the input into the output and writes each
//! block's total to a block-sums array; that array is scanned in place the same way, and so on
//! until a level has a single block, whose total is the grand total; then every level adds its
//! scanned block sums back, top-down. 16 M elements take 3 levels. All passes are encoded into
//! the caller's command encoder: scanning costs no CPU↔GPU sync by itself.
//!
//! Two variants of the in-workgroup step, same results: `Portable` (workgroup memory and
//! barriers, runs everywhere) and `Subgroup` (subgroup scans, needs `Features::SUBGROUP`).

use wgpu::util::DeviceExt;

use super::context::{buffer_entry as entry, workgroup_grid as grid, GpuContext, GpuError};

/// Elements per workgroup block; must match `BLOCK` in shaders/prefix_sum.wgsl.
pub const BLOCK_LEN: u32 = 2048;

const COMMON_WGSL: &str = include_str!("../../shaders/prefix_sum.wgsl");
const WORKGROUP_WGSL: &str = include_str!("../../shaders/prefix_sum_workgroup.wgsl");
const SUBGROUP_WGSL: &str = include_str!("../../shaders/prefix_sum_subgroup.wgsl");

/// Errors of the prefix-sum launcher.
#[derive(Debug, thiserror::Error)]
pub enum PrefixSumError {
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error("subgroup prefix sum requested, but the adapter {adapter:?} has no SUBGROUP feature")]
    SubgroupsUnavailable { adapter: String },
    #[error(
        "scan of {len} elements exceeds the scratch capacity of {capacity}; make a larger scratch"
    )]
    ScratchTooSmall { len: u32, capacity: u32 },
    #[error(
        "scan of {len} elements needs {needed} bytes, more than the device's storage binding limit \
         of {limit} bytes"
    )]
    TooLong { len: u32, needed: u64, limit: u64 },
    #[error(
        "{which} buffer holds {size} bytes, fewer than the {needed} bytes a scan of {len} needs"
    )]
    BufferTooSmall {
        which: &'static str,
        size: u64,
        needed: u64,
        len: u32,
    },
    #[error("{which} buffer lacks STORAGE usage")]
    NotStorage { which: &'static str },
}

/// Which in-workgroup algorithm to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScanVariant {
    /// Workgroup memory and barriers only; works on every adapter.
    Portable,
    /// Subgroup scans; needs `wgpu::Features::SUBGROUP`.
    Subgroup,
}

impl ScanVariant {
    /// `Subgroup` where the device has subgroups, else `Portable`.
    pub fn best_for(ctx: &GpuContext) -> Self {
        if ctx.features().subgroups {
            Self::Subgroup
        } else {
            Self::Portable
        }
    }
}

/// The scan's pipelines, created once per context.
pub struct PrefixSum {
    variant: ScanVariant,
    scan_blocks: wgpu::ComputePipeline,
    scan_blocks_in_place: wgpu::ComputePipeline,
    add_block_offsets: wgpu::ComputePipeline,
}

/// Per-level block-sum buffers and the 4-byte total, sized for scans up to `capacity` elements.
/// Reusable across scans; the total stays valid in [`PrefixSumScratch::total`] until the next
/// scan that uses this scratch.
pub struct PrefixSumScratch {
    capacity: u32,
    /// Block sums of level k (k = 0 for the input); the last level's is `total`.
    level_sums: Vec<wgpu::Buffer>,
    total: wgpu::Buffer,
}

impl PrefixSumScratch {
    pub fn capacity(&self) -> u32 {
        self.capacity
    }

    /// Bytes of GPU buffers held (block sums and total).
    pub fn allocated_bytes(&self) -> u64 {
        self.level_sums.iter().map(|b| b.size()).sum::<u64>() + self.total.size()
    }

    /// A 4-byte storage buffer (`STORAGE | COPY_SRC | COPY_DST`) holding the last scan's total.
    pub fn total(&self) -> &wgpu::Buffer {
        &self.total
    }
}

/// Element counts of each level's data: `[len, blocks(len), blocks(blocks(len)), …, ≤ BLOCK_LEN]`.
fn level_lens(len: u32) -> Vec<u32> {
    let mut lens = vec![len];
    let mut current = len;
    while current > BLOCK_LEN {
        current = current.div_ceil(BLOCK_LEN);
        lens.push(current);
    }
    lens
}

impl PrefixSum {
    /// Pipelines for the best variant the device supports.
    pub fn new(ctx: &GpuContext) -> Result<Self, PrefixSumError> {
        Self::with_variant(ctx, ScanVariant::best_for(ctx))
    }

    /// Pipelines for a chosen variant (tests run both).
    pub fn with_variant(ctx: &GpuContext, variant: ScanVariant) -> Result<Self, PrefixSumError> {
        let source = match variant {
            ScanVariant::Portable => format!("{WORKGROUP_WGSL}\n{COMMON_WGSL}"),
            ScanVariant::Subgroup => {
                if !ctx.features().subgroups {
                    return Err(PrefixSumError::SubgroupsUnavailable {
                        adapter: ctx.adapter_info().name.clone(),
                    });
                }
                format!("{SUBGROUP_WGSL}\n{COMMON_WGSL}")
            }
        };
        let module = ctx.shader_module("prefix_sum", &source)?;
        let pipeline = |entry| ctx.compute_pipeline_from_module("prefix_sum", &module, entry);
        Ok(Self {
            variant,
            scan_blocks: pipeline("scan_blocks")?,
            scan_blocks_in_place: pipeline("scan_blocks_in_place")?,
            add_block_offsets: pipeline("add_block_offsets")?,
        })
    }

    pub fn variant(&self) -> ScanVariant {
        self.variant
    }

    /// Scratch for scans of up to `capacity` elements.
    pub fn scratch(&self, ctx: &GpuContext, capacity: u32) -> PrefixSumScratch {
        let lens = level_lens(capacity);
        let level_sums = lens[..lens.len() - 1]
            .iter()
            .map(|&len| {
                ctx.storage_buffer_zeroed(
                    "prefix_sum block sums",
                    u64::from(len.div_ceil(BLOCK_LEN)) * 4,
                    wgpu::BufferUsages::empty(),
                )
            })
            .collect();
        let total = ctx.storage_buffer_zeroed("prefix_sum total", 4, wgpu::BufferUsages::empty());
        PrefixSumScratch {
            capacity,
            level_sums,
            total,
        }
    }

    /// Encode an exclusive scan of the first `len` elements of `input` into `output` (which may be
    /// the same buffer: the scan then runs in place) and of their total into `scratch.total()`.
    /// Only encodes; nothing runs until the caller submits `encoder`.
    pub fn scan_exclusive(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        input: &wgpu::Buffer,
        output: &wgpu::Buffer,
        len: u32,
        scratch: &PrefixSumScratch,
    ) -> Result<(), PrefixSumError> {
        let needed = u64::from(len) * 4;
        let limit = ctx.limits().max_storage_buffer_binding_size;
        if needed > limit {
            return Err(PrefixSumError::TooLong { len, needed, limit });
        }
        if len > scratch.capacity {
            return Err(PrefixSumError::ScratchTooSmall {
                len,
                capacity: scratch.capacity,
            });
        }
        for (which, buffer) in [("input", input), ("output", output)] {
            if !buffer.usage().contains(wgpu::BufferUsages::STORAGE) {
                return Err(PrefixSumError::NotStorage { which });
            }
            if buffer.size() < needed {
                return Err(PrefixSumError::BufferTooSmall {
                    which,
                    size: buffer.size(),
                    needed,
                    len,
                });
            }
        }
        if len == 0 {
            encoder.clear_buffer(&scratch.total, 0, None);
            return Ok(());
        }

        let lens = level_lens(len);
        let levels = lens.len();
        // Level k reads/writes `data(k)` and writes its block totals to `sums(k)`.
        let sums = |k: usize| -> &wgpu::Buffer {
            if k + 1 == levels {
                &scratch.total
            } else {
                &scratch.level_sums[k]
            }
        };
        let data = |k: usize| -> &wgpu::Buffer {
            if k == 0 {
                output
            } else {
                &scratch.level_sums[k - 1]
            }
        };
        let max_dim = ctx.limits().max_compute_workgroups_per_dimension;
        let device = ctx.device();
        let params: Vec<wgpu::Buffer> = lens
            .iter()
            .map(|&level_len| {
                device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("prefix_sum params"),
                    contents: bytemuck::cast_slice(&[level_len, level_len.div_ceil(BLOCK_LEN)]),
                    usage: wgpu::BufferUsages::STORAGE,
                })
            })
            .collect();

        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("prefix_sum"),
            timestamp_writes: None,
        });
        // Up: scan every level's blocks. wgpu orders the dispatches of one pass by their storage
        // dependencies, so a level sees the previous level's block sums.
        for k in 0..levels {
            let in_place = k > 0 || input == output;
            let pipeline = if in_place {
                &self.scan_blocks_in_place
            } else {
                &self.scan_blocks
            };
            let mut entries = vec![entry(1, data(k)), entry(2, sums(k)), entry(3, &params[k])];
            if !in_place {
                entries.push(entry(0, input));
            }
            let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("prefix_sum scan"),
                layout: &pipeline.get_bind_group_layout(0),
                entries: &entries,
            });
            let (x, y) = grid(lens[k].div_ceil(BLOCK_LEN), max_dim);
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &bind_group, &[]);
            pass.dispatch_workgroups(x, y, 1);
        }
        // Down: add each level's scanned block sums back into the level below.
        for k in (0..levels - 1).rev() {
            let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("prefix_sum add"),
                layout: &self.add_block_offsets.get_bind_group_layout(0),
                entries: &[entry(1, data(k)), entry(3, &params[k]), entry(4, sums(k))],
            });
            let (x, y) = grid(lens[k].div_ceil(BLOCK_LEN), max_dim);
            pass.set_pipeline(&self.add_block_offsets);
            pass.set_bind_group(0, &bind_group, &[]);
            pass.dispatch_workgroups(x, y, 1);
        }
        Ok(())
    }

    /// Upload `values`, scan, read back: `(exclusive scan, total)`, both wrapping. One sync.
    pub fn scan_exclusive_vec(
        &self,
        ctx: &GpuContext,
        values: &[u32],
    ) -> Result<(Vec<u32>, u32), PrefixSumError> {
        let len = u32::try_from(values.len()).map_err(|_| PrefixSumError::TooLong {
            len: u32::MAX,
            needed: values.len() as u64 * 4,
            limit: ctx.limits().max_storage_buffer_binding_size,
        })?;
        let input =
            ctx.storage_buffer_from_slice("prefix_sum input", values, wgpu::BufferUsages::empty());
        let output = ctx.storage_buffer_zeroed(
            "prefix_sum output",
            u64::from(len) * 4,
            wgpu::BufferUsages::empty(),
        );
        let scratch = self.scratch(ctx, len);
        let mut encoder = ctx.encoder("prefix_sum");
        self.scan_exclusive(ctx, &mut encoder, &input, &output, len, &scratch)?;
        let mut reads = ctx
            .submit_and_read::<u32>(encoder, &[(&output, u64::from(len)), (scratch.total(), 1)])?;
        let total = reads.pop().and_then(|t| t.first().copied()).unwrap_or(0);
        let scanned = reads.pop().unwrap_or_default();
        Ok((scanned, total))
    }
}

/// The CPU reference: wrapping exclusive scan and total.
pub fn scan_exclusive_cpu(values: &[u32]) -> (Vec<u32>, u32) {
    let mut out = Vec::with_capacity(values.len());
    let mut run = 0u32;
    for &value in values {
        out.push(run);
        run = run.wrapping_add(value);
    }
    (out, run)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_lens_reduce_to_one_block() {
        assert_eq!(level_lens(0), vec![0]);
        assert_eq!(level_lens(BLOCK_LEN), vec![BLOCK_LEN]);
        assert_eq!(level_lens(BLOCK_LEN + 1), vec![BLOCK_LEN + 1, 2]);
        assert_eq!(level_lens(16 << 20), vec![16 << 20, 8192, 4]);
    }

    #[test]
    fn grid_covers_blocks_within_limit() {
        for blocks in [1, 65535, 65536, 200_000, 4_000_000] {
            let (x, y) = grid(blocks, 65535);
            assert!(x <= 65535 && y <= 65535);
            assert!(u64::from(x) * u64::from(y) >= u64::from(blocks));
        }
    }

    #[test]
    fn cpu_scan_wraps() {
        let (out, total) = scan_exclusive_cpu(&[u32::MAX, 2, 3]);
        assert_eq!(out, vec![0, u32::MAX, 1]);
        assert_eq!(total, 4);
    }
}
