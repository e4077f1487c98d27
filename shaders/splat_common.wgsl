// Structs and helpers shared by the tile, rasterize and rasterize-backward kernels (prepended to
// each of those files by src/splat/gpu/tiles.rs and raster.rs). Layouts: src/splat/gpu/layout.rs.

const TILE: u32 = 16u;

struct RenderUniforms {
    rotation: mat3x3f,
    translation: vec3f, near: f32,
    focal: vec2f, principal: vec2f,
    image_size: vec2u, tile_count: vec2u,
    background: vec3f, eps2d: f32,
    alpha_min: f32, alpha_max: f32, transmittance_min: f32, max_mahalanobis_sq: f32,
    num_gaussians: u32, sh_degree: u32, antialiased: u32, _pad: u32,
}

struct Projected {
    mean2d: vec2f, depth: f32, opacity: f32,
    conic: vec3f, _pad0: f32,
    color: vec3f, _pad1: f32,
    normal: vec3f, _pad2: f32,
    extent: vec2f, m2_max: f32, _pad3: f32,
}

// Tiles [x0, x1) × [y0, y1) touched by the box mean2d ± extent, clipped to the tile grid; empty
// (x1 ≤ x0 or y1 ≤ y0) for a culled Gaussian. Tile (tx, ty) covers [16tx, 16tx + 16) × …, and
// the box is closed, so every pixel centre inside the box lies in a returned tile. The count
// and write passes both call this on the same stored values, so they agree bit for bit; the
// CPU twin is `tiles::tile_rect`. ×(1/16) is exact, so only the subtraction/addition round.
fn tile_rect(p: Projected, tiles: vec2u) -> vec4u {
    if p.opacity == 0.0 {
        return vec4u(0u);
    }
    let lo = floor((p.mean2d - p.extent) * 0.0625);
    let hi = floor((p.mean2d + p.extent) * 0.0625) + 1.0;
    let limit = vec2f(tiles);
    let lo_c = clamp(lo, vec2f(0.0), limit);
    let hi_c = clamp(hi, vec2f(0.0), limit);
    return vec4u(vec2u(lo_c), vec2u(hi_c));
}

// m² = dᵀQd with Q = (q.x q.y; q.y q.z).
fn quad_form(q: vec3f, d: vec2f) -> f32 {
    return q.x * d.x * d.x + 2.0 * q.y * d.x * d.y + q.z * d.y * d.y;
}

// The smallest m² over the offsets d ∈ [lo, hi] (a box of pixel-centre offsets from the mean).
// Q is positive definite, so the minimum is 0 when the box holds d = 0, else on an edge, where
// it is the 1D minimum clamped to the edge. CPU twin: `tiles::box_min_m2`, same f32 operations.
fn box_min_m2(q: vec3f, lo: vec2f, hi: vec2f) -> f32 {
    if lo.x <= 0.0 && hi.x >= 0.0 && lo.y <= 0.0 && hi.y >= 0.0 {
        return 0.0;
    }
    let y_lo = clamp(-q.y * lo.x / q.z, lo.y, hi.y);
    let y_hi = clamp(-q.y * hi.x / q.z, lo.y, hi.y);
    let x_lo = clamp(-q.y * lo.y / q.x, lo.x, hi.x);
    let x_hi = clamp(-q.y * hi.y / q.x, lo.x, hi.x);
    return min(
        min(quad_form(q, vec2f(lo.x, y_lo)), quad_form(q, vec2f(hi.x, y_hi))),
        min(quad_form(q, vec2f(x_lo, lo.y)), quad_form(q, vec2f(x_hi, hi.y))),
    );
}

// The m² bound of the tile test: m2_max plus a slack for f32 rounding. A pixel that the
// rasterizer composites has f32 m² ≤ m2_max; its exact m² and the exact box minimum differ
// from their f32 values by a few ulp of the terms |a dx²| + |2b dx dy| + |c dy²|, which are at
// most (1 + ρ)/(1 − ρ) · m² with ρ = |b|/√(ac) (ρ < 1: Q is positive definite). A slack of 1e-4
// relative to that bound is ~1000 ulp, which also covers exp/log rounding at the α cut (an α
// error ε moves the cut by 2ε in m²; the absolute 1e-5 covers m2_max ≈ 0). ρ rounded to ≥ 1
// disables the test.
fn tile_m2_bound(p: Projected) -> f32 {
    let root = sqrt(p.conic.x * p.conic.z);
    let b = abs(p.conic.y);
    if !(b < root) {
        return 3.0e38;
    }
    let spread = (root + b) / (root - b);
    return p.m2_max * (1.0 + 1.0e-4 * (2.0 + spread)) + 1.0e-5;
}

// Whether tile (tx, ty) holds a pixel centre that `p` may reach: the ellipse m² ≤ m2_max meets
// the box of the tile's pixel centres (clipped to the image). The AABB `tile_rect` keeps
// tiles that only the box's corners reach; for elongated, rotated ellipses most of them.
fn tile_touched(p: Projected, tile: vec2u, image_size: vec2u, bound: f32) -> bool {
    let first = vec2f(tile * TILE) + vec2f(0.5);
    let last = min(first + vec2f(15.0), vec2f(image_size) - vec2f(0.5));
    return box_min_m2(p.conic, first - p.mean2d, last - p.mean2d) <= bound;
}

// Which 8-pixel half-rows of tile `tile` the ellipse may reach (bound: `tile_m2_bound`): bit
// 2·row + half for pixel row `row` (0–15) of the tile and columns 8·half … 8·half + 7. Each is
// the 1D minimum of m² along the half-row's pixel centres (clamped to its ends), the first and
// last pixels' offsets computed as the rasterizer computes d = pixel − mean2d. The rasterizers
// skip a Gaussian for the pixels whose bit is clear, so the mask never drops a contribution.
fn half_row_mask(p: Projected, tile: vec2u, bound: f32) -> u32 {
    let first = tile * TILE;
    var mask = 0u;
    for (var row = 0u; row < TILE; row++) {
        let y = (f32(first.y + row) + 0.5) - p.mean2d.y;
        let x_min = -p.conic.y * y / p.conic.x;
        for (var half = 0u; half < 2u; half++) {
            let x_lo = (f32(first.x + 8u * half) + 0.5) - p.mean2d.x;
            let x_hi = (f32(first.x + 8u * half + 7u) + 0.5) - p.mean2d.x;
            let x = clamp(x_min, x_lo, x_hi);
            if quad_form(p.conic, vec2f(x, y)) <= bound {
                mask |= 1u << (2u * row + half);
            }
        }
    }
    return mask;
}

// One Gaussian at one pixel, the reference's `pixel_contributions` rules 1–2.
struct Eval {
    // false: skipped (outside m²_max or α < alpha_min).
    hit: bool,
    // α after the clamp; true when clamped to alpha_max (no α gradient).
    alpha: f32,
    clamped: bool,
    // exp(−½ m²)
    gauss: f32,
    // pixel − mean2d
    d: vec2f,
}

// The render constants that the per-pixel rules read, loaded once per invocation (`cuts(u)`):
// read from the storage buffer at every pixel they cost lavapipe a load each time.
struct Cuts {
    m2_max: f32,
    alpha_min: f32,
    alpha_max: f32,
    t_min: f32,
}

fn cuts(u: RenderUniforms) -> Cuts {
    return Cuts(u.max_mahalanobis_sq, u.alpha_min, u.alpha_max, u.transmittance_min);
}

fn evaluate(pixel: vec2f, mean2d: vec2f, conic: vec3f, opacity: f32, q: Cuts) -> Eval {
    var e: Eval;
    e.d = pixel - mean2d;
    let m2 = conic.x * e.d.x * e.d.x + 2.0 * conic.y * e.d.x * e.d.y + conic.z * e.d.y * e.d.y;
    e.hit = false;
    e.alpha = 0.0;
    e.clamped = false;
    e.gauss = 0.0;
    if !(m2 <= q.m2_max) {
        return e;
    }
    e.gauss = exp(-0.5 * m2);
    let raw = opacity * e.gauss;
    e.clamped = raw > q.alpha_max;
    e.alpha = select(raw, q.alpha_max, e.clamped);
    e.hit = e.alpha >= q.alpha_min;
    return e;
}

fn pixel_centre(px: vec2u) -> vec2f {
    return vec2f(px) + vec2f(0.5);
}
