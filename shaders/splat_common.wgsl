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
    extent: vec2f, _pad3: vec2f,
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

fn evaluate(pixel: vec2f, mean2d: vec2f, conic: vec3f, opacity: f32, u: RenderUniforms) -> Eval {
    var e: Eval;
    e.d = pixel - mean2d;
    let m2 = conic.x * e.d.x * e.d.x + 2.0 * conic.y * e.d.x * e.d.y + conic.z * e.d.y * e.d.y;
    e.hit = false;
    e.alpha = 0.0;
    e.clamped = false;
    e.gauss = 0.0;
    if !(m2 <= u.max_mahalanobis_sq) {
        return e;
    }
    e.gauss = exp(-0.5 * m2);
    let raw = opacity * e.gauss;
    e.clamped = raw > u.alpha_max;
    e.alpha = select(raw, u.alpha_max, e.clamped);
    e.hit = e.alpha >= u.alpha_min;
    return e;
}

fn pixel_centre(px: vec2u) -> vec2f {
    return vec2f(px) + vec2f(0.5);
}
