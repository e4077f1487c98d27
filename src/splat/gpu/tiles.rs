//! Tile binning: which depth-sorted Gaussians touch each 16×16 tile (shaders/splat_tiles.wgsl).
//!
//! 1. `depth_keys` + a stable 32-bit [`RadixSort`] of the `N` Gaussians by depth bits (ties keep
//!    index order: the reference's front-to-back order). Sorting the Gaussians first, rather
//!    than all `M` (tile, Gaussian) intersections by depth, gives the same final lists with
//!    `N` keys instead of `M` in the 8-pass sort.
//! 2. `count_tiles` per sorted Gaussian (the tiles of the rectangle of [`tile_rect`] that its
//!    ellipse reaches, [`tile_touched`]; culled → 0), exclusive
//!    [`PrefixSum`]; the total `M` is **read back: one sync per frame**. The alternative, a
//!    capacity buffer re-run when exceeded, saves that sync only with indirect dispatches and
//!    GPU-computed sort parameters; every later stage here is sized on the CPU from `M`.
//! 3. `write_tiles`: (tile id, Gaussian) pairs in depth order; a stable radix sort by tile id
//!    over `bits_for(num_tiles − 1)` bits (one pass for ≤ 16 tiles, three for ≤ 4096) keeps
//!    depth order within a tile.
//! 4. `tile_ranges`: `[start, end)` per tile into the sorted list.
//!
//! Buffers ([`TileBuffers`]) are reused across frames and grow (×1.5 slack) when too small.

use wgpu::util::DeviceExt;

use super::error::SplatGpuError;
use super::layout::{ProjectedGpu, RenderUniforms, TILE_SIZE};
use super::sort::{bits_for, RadixSort, RadixSortBuffers};
use crate::gpu::{GpuContext, PrefixSum, PrefixSumScratch, ScanVariant};

pub(crate) const COMMON_WGSL: &str = include_str!("../../../shaders/splat_common.wgsl");
const TILES_WGSL: &str = include_str!("../../../shaders/splat_tiles.wgsl");
const WG: u32 = 256;

/// The tile rectangle `[x0, y0, x1, y1)` (tile coordinates, clipped to the grid) that a
/// Gaussian's box `mean2d ± extent` touches; empty for a culled record. CPU twin of WGSL
/// `tile_rect` in shaders/splat_common.wgsl, same f32 operations.
pub fn tile_rect(p: &ProjectedGpu, tile_count: [u32; 2]) -> [u32; 4] {
    if p.is_culled() {
        return [0; 4];
    }
    let mut out = [0; 4];
    for axis in 0..2 {
        let limit = tile_count[axis] as f32;
        let lo = ((p.mean2d[axis] - p.extent[axis]) * 0.0625).floor();
        let hi = ((p.mean2d[axis] + p.extent[axis]) * 0.0625).floor() + 1.0;
        out[axis] = lo.clamp(0.0, limit) as u32;
        out[axis + 2] = hi.clamp(0.0, limit) as u32;
    }
    out
}

/// `dᵀQd`, `Q = (q0 q1; q1 q2)`; CPU twin of WGSL `quad_form`.
fn quad_form(q: [f32; 3], d: [f32; 2]) -> f32 {
    q[0] * d[0] * d[0] + 2.0 * q[1] * d[0] * d[1] + q[2] * d[1] * d[1]
}

/// The smallest `m²` over offsets `d ∈ [lo, hi]` from the mean; CPU twin of WGSL `box_min_m2`
/// (shaders/splat_common.wgsl), same f32 operations.
pub fn box_min_m2(q: [f32; 3], lo: [f32; 2], hi: [f32; 2]) -> f32 {
    if lo[0] <= 0.0 && hi[0] >= 0.0 && lo[1] <= 0.0 && hi[1] >= 0.0 {
        return 0.0;
    }
    // WGSL clamp(e, lo, hi) = min(max(e, lo), hi); f32::clamp panics on NaN bounds.
    let clamp = |e: f32, a: f32, b: f32| e.max(a).min(b);
    let y_lo = clamp(-q[1] * lo[0] / q[2], lo[1], hi[1]);
    let y_hi = clamp(-q[1] * hi[0] / q[2], lo[1], hi[1]);
    let x_lo = clamp(-q[1] * lo[1] / q[0], lo[0], hi[0]);
    let x_hi = clamp(-q[1] * hi[1] / q[0], lo[0], hi[0]);
    quad_form(q, [lo[0], y_lo])
        .min(quad_form(q, [hi[0], y_hi]))
        .min(quad_form(q, [x_lo, lo[1]]).min(quad_form(q, [x_hi, hi[1]])))
}

/// The `m²` bound of the tile test (`m2_max` plus an f32-rounding slack; WGSL `tile_m2_bound`
/// explains its size).
pub fn tile_m2_bound(p: &ProjectedGpu) -> f32 {
    let root = (p.conic[0] * p.conic[2]).sqrt();
    let b = p.conic[1].abs();
    // Also true for NaN: then the test keeps every tile of the box.
    let degenerate = b.partial_cmp(&root) != Some(std::cmp::Ordering::Less);
    if degenerate {
        return 3.0e38;
    }
    let spread = (root + b) / (root - b);
    p.m2_max * (1.0 + 1.0e-4 * (2.0 + spread)) + 1.0e-5
}

/// Whether tile `tile` holds a pixel centre (of a `image_size` image) that `p` may reach; CPU
/// twin of WGSL `tile_touched`. `bound` is [`tile_m2_bound`]`(p)`.
pub fn tile_touched(p: &ProjectedGpu, tile: [u32; 2], image_size: [u32; 2], bound: f32) -> bool {
    let mut lo = [0.0; 2];
    let mut hi = [0.0; 2];
    for axis in 0..2 {
        let first = (tile[axis] * TILE_SIZE) as f32 + 0.5;
        let last = (first + 15.0).min(image_size[axis] as f32 - 0.5);
        lo[axis] = first - p.mean2d[axis];
        hi[axis] = last - p.mean2d[axis];
    }
    box_min_m2(p.conic, lo, hi) <= bound
}

/// Tile lists: per tile `[start, end)` into `gaussians` (Gaussian indices, front to back).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct TileLists {
    pub ranges: Vec<[u32; 2]>,
    pub gaussians: Vec<u32>,
}

/// The CPU construction of the tile lists from the same f32 records (tests).
pub fn tile_lists_cpu(projected: &[ProjectedGpu], uniforms: &RenderUniforms) -> TileLists {
    let [tx, ty] = uniforms.tile_count;
    let mut order: Vec<u32> = (0..projected.len() as u32).collect();
    order.sort_by_key(|&i| projected[i as usize].depth.to_bits()); // stable: ties by index
    let mut per_tile = vec![Vec::new(); (tx * ty) as usize];
    for &g in &order {
        let p = &projected[g as usize];
        let [x0, y0, x1, y1] = tile_rect(p, uniforms.tile_count);
        let bound = tile_m2_bound(p);
        for y in y0..y1 {
            for x in x0..x1 {
                if tile_touched(p, [x, y], uniforms.image_size, bound) {
                    per_tile[(y * tx + x) as usize].push(g);
                }
            }
        }
    }
    let mut lists = TileLists::default();
    for list in per_tile {
        let start = lists.gaussians.len() as u32;
        lists.gaussians.extend(list);
        let end = lists.gaussians.len() as u32;
        lists
            .ranges
            .push(if end > start { [start, end] } else { [0, 0] });
    }
    lists
}

/// Pipelines of the binning stage.
pub struct TileKernels {
    depth_keys: wgpu::ComputePipeline,
    count_tiles: wgpu::ComputePipeline,
    write_tiles: wgpu::ComputePipeline,
    tile_ranges: wgpu::ComputePipeline,
    scan: PrefixSum,
    sort: RadixSort,
}

/// Per-frame binning buffers, reused while sizes fit.
pub struct TileBuffers {
    gaussian_capacity: u32,
    /// After binning: `values[0]` = Gaussian indices front to back.
    depth_sort: RadixSortBuffers,
    counts: wgpu::Buffer,
    offsets: wgpu::Buffer,
    scan_scratch: PrefixSumScratch,
    /// After binning: `keys[0]` = tile ids, `values[0]` = Gaussian indices, sorted by tile, then
    /// depth.
    tile_sort: RadixSortBuffers,
    tile_capacity: u32,
    /// `[start, end)` per tile (`vec2u`), room for `ranges_capacity` tiles.
    ranges: wgpu::Buffer,
    ranges_capacity: u32,
    num_tiles: u32,
    num_intersections: u32,
}

impl TileBuffers {
    /// The sorted Gaussian indices, tile by tile (`num_intersections` valid entries).
    pub fn tile_gaussians(&self) -> &wgpu::Buffer {
        &self.tile_sort.values[0]
    }

    /// `[start, end)` per tile (`array<vec2u>`, `num_tiles` entries).
    pub fn ranges(&self) -> &wgpu::Buffer {
        &self.ranges
    }

    /// Tile–Gaussian pairs of the last binned frame.
    pub fn num_intersections(&self) -> u32 {
        self.num_intersections
    }

    pub fn num_tiles(&self) -> u32 {
        self.num_tiles
    }

    /// Bytes of GPU buffers held (both sorts, counts, offsets, scan scratch, ranges).
    pub fn allocated_bytes(&self) -> u64 {
        self.depth_sort.allocated_bytes()
            + self.tile_sort.allocated_bytes()
            + self.counts.size()
            + self.offsets.size()
            + self.scan_scratch.allocated_bytes()
            + self.ranges.size()
    }

    /// Reads the lists back (one sync; tests).
    pub fn read(&self, ctx: &GpuContext) -> Result<TileLists, SplatGpuError> {
        let encoder = ctx.encoder("tile lists read");
        let mut reads = ctx.submit_and_read::<u32>(
            encoder,
            &[
                (&self.ranges, u64::from(self.num_tiles) * 2),
                (self.tile_gaussians(), u64::from(self.num_intersections)),
            ],
        )?;
        let gaussians = reads.pop().unwrap_or_default();
        let flat = reads.pop().unwrap_or_default();
        Ok(TileLists {
            ranges: flat.chunks_exact(2).map(|c| [c[0], c[1]]).collect(),
            gaussians,
        })
    }
}

/// Workgroups of `WG` threads covering `threads`, folded into y beyond the per-dimension limit.
pub(crate) fn grid_1d(threads: u32, max_per_dimension: u32) -> (u32, u32) {
    crate::gpu::workgroup_grid(threads.div_ceil(WG), max_per_dimension)
}

fn grown(needed: u32) -> u32 {
    needed.saturating_add(needed / 2).max(1024)
}

impl TileKernels {
    pub fn new(ctx: &GpuContext) -> Result<Self, SplatGpuError> {
        let module = ctx.shader_module("splat_tiles", &format!("{COMMON_WGSL}\n{TILES_WGSL}"))?;
        let pipeline = |entry| ctx.compute_pipeline_from_module("splat_tiles", &module, entry);
        Ok(Self {
            depth_keys: pipeline("depth_keys")?,
            count_tiles: pipeline("count_tiles")?,
            write_tiles: pipeline("write_tiles")?,
            tile_ranges: pipeline("tile_ranges")?,
            scan: PrefixSum::with_variant(ctx, ScanVariant::best_for(ctx))?,
            sort: RadixSort::new(ctx)?,
        })
    }

    /// Empty buffers; the first [`Self::bin`] sizes them.
    pub fn buffers(&self, ctx: &GpuContext) -> TileBuffers {
        self.buffers_for(ctx, 0, 0, 0)
    }

    fn buffers_for(
        &self,
        ctx: &GpuContext,
        gaussians: u32,
        intersections: u32,
        tiles: u32,
    ) -> TileBuffers {
        let n_bytes = u64::from(gaussians.max(1)) * 4;
        let zeroed =
            |label, bytes| ctx.storage_buffer_zeroed(label, bytes, wgpu::BufferUsages::empty());
        TileBuffers {
            gaussian_capacity: gaussians,
            depth_sort: self.sort.buffers(ctx, gaussians),
            counts: zeroed("tile counts", n_bytes),
            offsets: zeroed("tile offsets", n_bytes),
            scan_scratch: self.scan.scratch(ctx, gaussians),
            tile_sort: self.sort.buffers(ctx, intersections),
            tile_capacity: intersections,
            ranges: zeroed("tile ranges", u64::from(tiles.max(1)) * 8),
            ranges_capacity: tiles.max(1),
            num_tiles: tiles,
            num_intersections: 0,
        }
    }

    /// Bins one frame. Appends the depth sort, the counts and their scan to `encoder`, submits it
    /// and reads the intersection total (**one sync**), then returns a new encoder holding the
    /// pair writes, the tile sort and the ranges (not submitted: the caller appends the
    /// rasterizer). `uniforms` must be the contents of `uniforms_buffer`.
    pub fn bin(
        &self,
        ctx: &GpuContext,
        mut encoder: wgpu::CommandEncoder,
        buffers: &mut TileBuffers,
        projected: &wgpu::Buffer,
        uniforms_buffer: &wgpu::Buffer,
        uniforms: &RenderUniforms,
    ) -> Result<wgpu::CommandEncoder, SplatGpuError> {
        let n = uniforms.num_gaussians;
        let num_tiles = uniforms.tile_count[0] * uniforms.tile_count[1];
        let needed_projected = u64::from(n) * std::mem::size_of::<ProjectedGpu>() as u64;
        if projected.size() < needed_projected {
            return Err(SplatGpuError::TooLarge {
                what: "num_gaussians × 80 bytes (projected buffer size)",
                got: needed_projected,
                limit: projected.size(),
            });
        }
        let expect_tiles = |size: u32| size.div_ceil(TILE_SIZE);
        if uniforms.tile_count != uniforms.image_size.map(expect_tiles) {
            return Err(SplatGpuError::Shape {
                what: "tile_count (uniforms)",
                got: num_tiles as usize,
                expected: (expect_tiles(uniforms.image_size[0])
                    * expect_tiles(uniforms.image_size[1])) as usize,
            });
        }
        if n > buffers.gaussian_capacity {
            let (tile_capacity, tiles) = (buffers.tile_capacity, buffers.ranges_capacity);
            *buffers = self.buffers_for(ctx, grown(n), tile_capacity, tiles.max(num_tiles));
        }
        if num_tiles > buffers.ranges_capacity {
            buffers.ranges = ctx.storage_buffer_zeroed(
                "tile ranges",
                u64::from(num_tiles) * 8,
                wgpu::BufferUsages::empty(),
            );
            buffers.ranges_capacity = num_tiles;
        }
        buffers.num_tiles = num_tiles;
        let max_dim = ctx.limits().max_compute_workgroups_per_dimension;
        let device = ctx.device();
        let params = |len: u32| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("bin params"),
                contents: bytemuck::cast_slice(&[len, 0, 0, 0]),
                usage: wgpu::BufferUsages::STORAGE,
            })
        };
        let params_n = params(n);
        let dispatch = |encoder: &mut wgpu::CommandEncoder,
                        pipeline: &wgpu::ComputePipeline,
                        entries: &[(u32, &wgpu::Buffer)],
                        threads: u32| {
            let entries: Vec<_> = entries
                .iter()
                .map(|&(binding, buffer)| wgpu::BindGroupEntry {
                    binding,
                    resource: buffer.as_entire_binding(),
                })
                .collect();
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("splat_tiles"),
                layout: &pipeline.get_bind_group_layout(0),
                entries: &entries,
            });
            let (x, y) = grid_1d(threads, max_dim);
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("splat_tiles"),
                timestamp_writes: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups(x, y, 1);
        };

        if n > 0 {
            let ds = &buffers.depth_sort;
            dispatch(
                &mut encoder,
                &self.depth_keys,
                &[
                    (0, projected),
                    (2, &params_n),
                    (3, &ds.keys[0]),
                    (4, &ds.values[0]),
                ],
                n,
            );
            self.sort.encode(ctx, &mut encoder, ds, n, 32)?;
            dispatch(
                &mut encoder,
                &self.count_tiles,
                &[
                    (0, projected),
                    (1, uniforms_buffer),
                    (2, &params_n),
                    (5, &ds.values[0]),
                    (6, &buffers.counts),
                ],
                n,
            );
        }
        self.scan.scan_exclusive(
            ctx,
            &mut encoder,
            &buffers.counts,
            &buffers.offsets,
            n,
            &buffers.scan_scratch,
        )?;
        let total = ctx
            .submit_and_read::<u32>(encoder, &[(buffers.scan_scratch.total(), 1)])?
            .pop()
            .and_then(|t| t.first().copied())
            .unwrap_or(0);
        let limit = ctx.limits().max_storage_buffer_binding_size / 4;
        if u64::from(total) > limit {
            return Err(SplatGpuError::TooLarge {
                what: "tile intersections (storage binding limit / 4 bytes)",
                got: total.into(),
                limit,
            });
        }
        if total > buffers.tile_capacity {
            buffers.tile_capacity = grown(total).min(limit as u32);
            buffers.tile_sort = self.sort.buffers(ctx, buffers.tile_capacity);
        }
        buffers.num_intersections = total;

        let mut encoder = ctx.encoder("splat tiles");
        encoder.clear_buffer(&buffers.ranges, 0, None);
        if total > 0 {
            let ts = &buffers.tile_sort;
            dispatch(
                &mut encoder,
                &self.write_tiles,
                &[
                    (0, projected),
                    (1, uniforms_buffer),
                    (2, &params_n),
                    (3, &ts.keys[0]),
                    (4, &ts.values[0]),
                    (5, &buffers.depth_sort.values[0]),
                    (7, &buffers.offsets),
                ],
                n,
            );
            self.sort.encode(
                ctx,
                &mut encoder,
                ts,
                total,
                bits_for(num_tiles.saturating_sub(1)),
            )?;
            let params_m = params(total);
            dispatch(
                &mut encoder,
                &self.tile_ranges,
                &[(2, &params_m), (8, &ts.keys[0]), (9, &buffers.ranges)],
                total,
            );
        }
        Ok(encoder)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The box minimum is a lower bound of m² at every point of the box and is attained (up to
    /// f32 rounding) on a fine grid, for rotated, elongated conics and boxes on all sides.
    #[test]
    fn box_min_m2_is_the_minimum_over_the_box() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..300 {
            let (long, short) = (rng.gen_range(1.0..30.0f32), rng.gen_range(0.5..3.0f32));
            let (sin, cos) = rng.gen_range(0.0..std::f32::consts::PI).sin_cos();
            let (l2, s2) = (long * long, short * short);
            let cov = [
                cos * cos * l2 + sin * sin * s2,
                cos * sin * (l2 - s2),
                sin * sin * l2 + cos * cos * s2,
            ];
            let det = cov[0] * cov[2] - cov[1] * cov[1];
            let q = [cov[2] / det, -cov[1] / det, cov[0] / det];
            let lo = [rng.gen_range(-40.0..40.0f32), rng.gen_range(-40.0..40.0f32)];
            let hi = [
                lo[0] + rng.gen_range(0.0..15.0),
                lo[1] + rng.gen_range(0.0..15.0),
            ];
            let got = box_min_m2(q, lo, hi);
            let steps = 60;
            let mut sampled = f32::INFINITY;
            for i in 0..=steps {
                for j in 0..=steps {
                    let t = [i as f32 / steps as f32, j as f32 / steps as f32];
                    let d = [0, 1].map(|a| lo[a] + t[a] * (hi[a] - lo[a]));
                    sampled = sampled.min(quad_form(q, d));
                }
            }
            assert!(got <= sampled * (1.0 + 1e-5) + 1e-6, "{got} > {sampled}");
            // The grid misses the exact minimiser by ≤ half a cell.
            let cell = (hi[0] - lo[0]).max(hi[1] - lo[1]) / steps as f32;
            let slack = 2.0 * cell * (q[0] + q[2]) * (sampled.sqrt() + cell) + 1e-5;
            assert!(sampled - got <= slack, "{got} ≪ {sampled}");
        }
    }
}
