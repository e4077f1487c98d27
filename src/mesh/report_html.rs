//! The quality report as one self-contained HTML page: a software-rasterized picture of the mesh
//! with its degenerate faces in red (PNG as a base64 data URI), the S3 histogram and the
//! gradation distribution as inline SVG bar charts, and the report table.
//!
//! The picture: orthographic 3/4 view (azimuth 35°, elevation 25°, y up), flat Lambert shading
//! of face normals (two-sided, so inconsistent orientation still shades), z-buffer, 2×2
//! supersampling. Degenerate faces are thin or of zero area and may cover no pixel, so each also
//! gets a red dot at its centroid where the centroid is not hidden.

use std::fmt::Write;
use std::path::Path;

use super::export::write_atomic;
use super::face_class::classify_face;
use super::quality::{size_ratios, QualityOptions};
use super::report::QualityDocument;
use super::trimesh::{cross, dot, norm, sub, TriMesh};
use super::MeshError;

/// Size of the rendering in pixels.
pub const RENDER_WIDTH: u32 = 800;
pub const RENDER_HEIGHT: u32 = 600;

const BACKGROUND: [f64; 3] = [1.0, 1.0, 1.0];
const SURFACE: [f64; 3] = [0.78, 0.80, 0.86];
const RED: [f64; 3] = [0.90, 0.08, 0.08];
const WIRE: [f64; 3] = [0.22, 0.24, 0.30];
/// Wireframe edge half-width in supersampled pixels (a 1-pixel line after the 2×2 box filter,
/// at least half dark wherever it falls): thin enough that a dense mesh does not turn solid.
const WIRE_HALF_WIDTH: f64 = 1.0;

/// How [`render_rgb_styled`] draws faces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RenderStyle {
    /// Flat Lambert shading.
    Shaded,
    /// Hidden-line wireframe: visible edges dark over a light, faintly shaded fill;
    /// highlighted faces red, edges and fill.
    Wireframe,
}

/// Renders `mesh` to RGB8 pixels (row-major, `width`·`height`·3 bytes); faces with
/// `highlight[f]` are red. Faces with out-of-range indices or non-finite vertices are skipped.
pub fn render_rgb(mesh: &TriMesh, highlight: &[bool], width: u32, height: u32) -> Vec<u8> {
    render_rgb_styled(mesh, highlight, width, height, RenderStyle::Shaded)
}

const SS: usize = 2;

/// The orthographic 3/4 view of a mesh fitted into a `w`×`h` (supersampled) frame.
struct View {
    center: [f64; 3],
    radius: f64,
    eye: [f64; 3],
    right: [f64; 3],
    up: [f64; 3],
    light: [f64; 3],
    scale: f64,
    mid: [f64; 2],
    size: [f64; 2],
}

impl View {
    /// The view of the vertices of `faces` (valid ones), `None` when there are none.
    fn fit(mesh: &TriMesh, faces: &[usize], w: usize, h: usize) -> Option<Self> {
        let corners = || {
            faces
                .iter()
                .flat_map(|&f| mesh.faces[f])
                .map(|v| mesh.positions[v as usize])
        };
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in corners() {
            for c in 0..3 {
                lo[c] = lo[c].min(p[c]);
                hi[c] = hi[c].max(p[c]);
            }
        }
        if lo[0] > hi[0] {
            return None;
        }
        let center = [0, 1, 2].map(|c| 0.5 * (lo[c] + hi[c]));
        let radius = (0.5 * norm(sub(hi, lo))).max(f64::MIN_POSITIVE);
        let (az, el) = (35f64.to_radians(), 25f64.to_radians());
        // Towards the eye; right and up span the image plane.
        let eye = [el.cos() * az.sin(), el.sin(), el.cos() * az.cos()];
        let right = unit(cross([0.0, 1.0, 0.0], eye));
        let up = cross(eye, right);
        let light = unit([eye[0] - 0.3, eye[1] + 0.4, eye[2]]);
        // Fit the projected extent of the used vertices into 90% of the frame.
        let (mut x_lo, mut x_hi, mut y_lo, mut y_hi) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for p in corners() {
            let d = sub(p, center);
            let (x, y) = (dot(d, right), dot(d, up));
            (x_lo, x_hi, y_lo, y_hi) = (x_lo.min(x), x_hi.max(x), y_lo.min(y), y_hi.max(y));
        }
        let extent_x = (x_hi - x_lo).max(1e-12 * radius);
        let extent_y = (y_hi - y_lo).max(1e-12 * radius);
        Some(Self {
            center,
            radius,
            eye,
            right,
            up,
            light,
            scale: 0.9 * (w as f64 / extent_x).min(h as f64 / extent_y),
            mid: [0.5 * (x_lo + x_hi), 0.5 * (y_lo + y_hi)],
            size: [w as f64, h as f64],
        })
    }

    /// Pixel x, y and depth towards the eye.
    fn project(&self, p: [f64; 3]) -> [f64; 3] {
        let d = sub(p, self.center);
        [
            0.5 * self.size[0] + self.scale * (dot(d, self.right) - self.mid[0]),
            0.5 * self.size[1] - self.scale * (dot(d, self.up) - self.mid[1]),
            dot(d, self.eye),
        ]
    }
}

/// [`render_rgb`] in either [`RenderStyle`].
pub fn render_rgb_styled(
    mesh: &TriMesh,
    highlight: &[bool],
    width: u32,
    height: u32,
    style: RenderStyle,
) -> Vec<u8> {
    let (w, h) = (width as usize * SS, height as usize * SS);
    let nv = mesh.positions.len();
    let valid: Vec<usize> = (0..mesh.faces.len())
        .filter(|&f| {
            mesh.faces[f].iter().all(|&v| {
                (v as usize) < nv && mesh.positions[v as usize].iter().all(|c| c.is_finite())
            })
        })
        .collect();
    let mut color = vec![BACKGROUND; w * h];
    let mut depth = vec![f64::NEG_INFINITY; w * h];
    if let Some(view) = View::fit(mesh, &valid, w, h) {
        for &fi in &valid {
            let p = mesh.faces[fi].map(|v| mesh.positions[v as usize]);
            let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
            let ln = norm(n);
            let shade = if ln > 0.0 {
                0.18 + 0.82 * (dot(n, view.light) / ln).abs()
            } else {
                1.0
            };
            let red = highlight.get(fi).copied().unwrap_or(false);
            let q = p.map(|x| view.project(x));
            let (fill, edge) = face_colors(style, red, shade);
            // Pixel distance to the edge opposite vertex k is b_k · 2·area / |that edge|.
            let twice_area = ((q[1][0] - q[0][0]) * (q[2][1] - q[0][1])
                - (q[2][0] - q[0][0]) * (q[1][1] - q[0][1]))
                .abs();
            let edge_len = [(1, 2), (2, 0), (0, 1)]
                .map(|(a, b)| (q[a][0] - q[b][0]).hypot(q[a][1] - q[b][1]).max(1e-12));
            fill_triangle(&q, w, h, |i, z, b| {
                if z > depth[i] {
                    depth[i] = z;
                    let near_edge =
                        (0..3).any(|k| b[k] * twice_area / edge_len[k] < WIRE_HALF_WIDTH);
                    color[i] = if style == RenderStyle::Wireframe && near_edge {
                        edge
                    } else {
                        fill
                    };
                }
            });
        }
        let red: Vec<usize> = valid
            .into_iter()
            .filter(|&f| highlight.get(f).copied().unwrap_or(false))
            .collect();
        centroid_dots(mesh, &red, &view, &depth, &mut color, w, h);
    }
    box_filter(&color, width as usize, height as usize)
}

/// Red dots at the centroids of `faces` where the centroid is not hidden behind other surface.
fn centroid_dots(
    mesh: &TriMesh,
    faces: &[usize],
    view: &View,
    depth: &[f64],
    color: &mut [[f64; 3]],
    w: usize,
    h: usize,
) {
    let dot_r = (3 * SS) as i64;
    let tol = 0.01 * view.radius;
    for &fi in faces {
        let p = mesh.faces[fi].map(|v| mesh.positions[v as usize]);
        let c = view.project([0, 1, 2].map(|k| (p[0][k] + p[1][k] + p[2][k]) / 3.0));
        let (cx, cy) = (c[0].floor() as i64, c[1].floor() as i64);
        if cx < 0 || cy < 0 || cx >= w as i64 || cy >= h as i64 {
            continue;
        }
        if c[2] < depth[cy as usize * w + cx as usize] - tol {
            continue;
        }
        for y in (cy - dot_r).max(0)..(cy + dot_r + 1).min(h as i64) {
            for x in (cx - dot_r).max(0)..(cx + dot_r + 1).min(w as i64) {
                if (x - cx).pow(2) + (y - cy).pow(2) <= dot_r * dot_r {
                    color[y as usize * w + x as usize] = RED;
                }
            }
        }
    }
}

/// The `SS`×`SS` supersamples of `color` box-filtered down to `width`×`height` RGB8.
fn box_filter(color: &[[f64; 3]], width: usize, height: usize) -> Vec<u8> {
    let w = width * SS;
    let mut out = Vec::with_capacity(width * height * 3);
    for y in 0..height {
        for x in 0..width {
            let mut acc = [0.0; 3];
            for dy in 0..SS {
                for dx in 0..SS {
                    let c = color[(y * SS + dy) * w + x * SS + dx];
                    for k in 0..3 {
                        acc[k] += c[k];
                    }
                }
            }
            for a in acc {
                out.push((a / (SS * SS) as f64 * 255.0).round().clamp(0.0, 255.0) as u8);
            }
        }
    }
    out
}

/// (fill, edge) colours of a face of Lambert factor `shade`.
fn face_colors(style: RenderStyle, red: bool, shade: f64) -> ([f64; 3], [f64; 3]) {
    match (style, red) {
        (RenderStyle::Shaded, false) => (SURFACE.map(|x| x * shade), SURFACE),
        (RenderStyle::Shaded, true) => (RED.map(|x| x * shade), RED),
        // A faint shade keeps the shape readable without hiding the edges.
        (RenderStyle::Wireframe, false) => ([0.80 + 0.18 * shade; 3], WIRE),
        (RenderStyle::Wireframe, true) => ([1.0, 0.55 + 0.2 * shade, 0.55 + 0.2 * shade], RED),
    }
}

fn unit(v: [f64; 3]) -> [f64; 3] {
    let l = norm(v);
    [v[0] / l, v[1] / l, v[2] / l]
}

/// Calls `plot(pixel index, depth, barycentrics)` for every pixel centre inside the screen
/// triangle `q` (x, y in pixels, z depth), either winding.
fn fill_triangle(
    q: &[[f64; 3]; 3],
    w: usize,
    h: usize,
    mut plot: impl FnMut(usize, f64, [f64; 3]),
) {
    let area =
        (q[1][0] - q[0][0]) * (q[2][1] - q[0][1]) - (q[2][0] - q[0][0]) * (q[1][1] - q[0][1]);
    if area == 0.0 || !area.is_finite() {
        return;
    }
    let x0 = q
        .iter()
        .map(|p| p[0])
        .fold(f64::INFINITY, f64::min)
        .floor()
        .max(0.0) as usize;
    let x1 = q
        .iter()
        .map(|p| p[0])
        .fold(f64::NEG_INFINITY, f64::max)
        .ceil()
        .min(w as f64) as usize;
    let y0 = q
        .iter()
        .map(|p| p[1])
        .fold(f64::INFINITY, f64::min)
        .floor()
        .max(0.0) as usize;
    let y1 = q
        .iter()
        .map(|p| p[1])
        .fold(f64::NEG_INFINITY, f64::max)
        .ceil()
        .min(h as f64) as usize;
    let edge = |a: [f64; 3], b: [f64; 3], x: f64, y: f64| {
        (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0])
    };
    for y in y0..y1 {
        for x in x0..x1 {
            let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
            let b0 = edge(q[1], q[2], px, py) / area;
            let b1 = edge(q[2], q[0], px, py) / area;
            let b2 = edge(q[0], q[1], px, py) / area;
            if b0 >= 0.0 && b1 >= 0.0 && b2 >= 0.0 {
                plot(
                    y * w + x,
                    b0 * q[0][2] + b1 * q[1][2] + b2 * q[2][2],
                    [b0, b1, b2],
                );
            }
        }
    }
}

/// PNG bytes of [`render_rgb`].
pub fn render_png(
    mesh: &TriMesh,
    highlight: &[bool],
    width: u32,
    height: u32,
) -> Result<Vec<u8>, MeshError> {
    render_png_styled(mesh, highlight, width, height, RenderStyle::Shaded)
}

/// PNG bytes of [`render_rgb_styled`].
pub fn render_png_styled(
    mesh: &TriMesh,
    highlight: &[bool],
    width: u32,
    height: u32,
    style: RenderStyle,
) -> Result<Vec<u8>, MeshError> {
    use image::ImageEncoder;
    let rgb = render_rgb_styled(mesh, highlight, width, height, style);
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(&rgb, width, height, image::ExtendedColorType::Rgb8)
        .map_err(|e| MeshError::Input(format!("PNG encoding of the rendering: {e}")))?;
    Ok(png)
}

/// Standard base64 (RFC 4648, with padding).
pub fn base64(bytes: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                s.push(T[((n >> (18 - 6 * k)) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// `s` with the HTML special characters escaped (text and attribute values).
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// An inline SVG bar chart of `counts` with one label per bar.
pub fn svg_bar_chart(title: &str, labels: &[String], counts: &[u64], color: &str) -> String {
    let (w, h, left, bottom, top) = (560.0, 240.0, 50.0, 46.0, 28.0);
    let n = counts.len().max(1) as f64;
    let max = counts.iter().copied().max().unwrap_or(0).max(1) as f64;
    let bw = (w - left - 10.0) / n;
    let ph = h - bottom - top;
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="11"><text x="{}" y="16" text-anchor="middle" font-size="13">{}</text>"#,
        w / 2.0,
        escape(title)
    );
    let _ = write!(
        s,
        r##"<line x1="{left}" y1="{}" x2="{}" y2="{}" stroke="#333"/><text x="{}" y="{}" text-anchor="end">{}</text><text x="{}" y="{}" text-anchor="end">0</text>"##,
        h - bottom,
        w - 10.0,
        h - bottom,
        left - 4.0,
        top + 4.0,
        max as u64,
        left - 4.0,
        h - bottom
    );
    for (i, &c) in counts.iter().enumerate() {
        let bh = ph * c as f64 / max;
        let x = left + i as f64 * bw;
        let _ = write!(
            s,
            r#"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="{color}"><title>{}: {c}</title></rect>"#,
            x + 1.0,
            h - bottom - bh,
            (bw - 2.0).max(1.0),
            bh,
            escape(labels.get(i).map(String::as_str).unwrap_or(""))
        );
        if c > 0 {
            let _ = write!(
                s,
                r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="9">{c}</text>"#,
                x + bw / 2.0,
                h - bottom - bh - 3.0
            );
        }
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="end" transform="rotate(-40 {:.1} {:.1})">{}</text>"#,
            x + bw / 2.0,
            h - bottom + 14.0,
            x + bw / 2.0,
            h - bottom + 14.0,
            escape(labels.get(i).map(String::as_str).unwrap_or(""))
        );
    }
    s.push_str("</svg>");
    s
}

/// Bin edges of the gradation chart (size ratio ≥ 1; the last bin is open).
const GRADATION_EDGES: [f64; 8] = [1.0, 1.1, 1.25, 1.5, 2.0, 3.0, 5.0, 10.0];

/// The page for `doc` about `mesh` (the mesh the document was computed from).
pub fn quality_html(
    doc: &QualityDocument,
    mesh: &TriMesh,
    options: &QualityOptions,
) -> Result<String, MeshError> {
    let nv = mesh.positions.len();
    let th = options.face_thresholds();
    let valid = |f: &[u32; 3]| {
        f.iter()
            .all(|&v| (v as usize) < nv && mesh.positions[v as usize].iter().all(|c| c.is_finite()))
    };
    let highlight: Vec<bool> = mesh
        .faces
        .iter()
        .map(|f| valid(f) && classify_face(f.map(|v| mesh.positions[v as usize]), &th).any())
        .collect();
    let red = highlight.iter().filter(|&&b| b).count();
    let png = render_png(mesh, &highlight, RENDER_WIDTH, RENDER_HEIGHT)?;

    let bins = doc.report.s3.histogram.len().max(1);
    let s3_labels: Vec<String> = (0..bins)
        .map(|b| {
            format!(
                "{:.2}–{:.2}",
                b as f64 / bins as f64,
                (b + 1) as f64 / bins as f64
            )
        })
        .collect();
    let s3_svg = svg_bar_chart(
        "S3 mean ratio (1 = equilateral): faces per bin",
        &s3_labels,
        &doc.report.s3.histogram,
        "#4a78c2",
    );
    let faces: Vec<[u32; 3]> = mesh.faces.iter().copied().filter(|f| valid(f)).collect();
    let (ratios, _) = size_ratios(&mesh.positions, &faces);
    let mut grad = vec![0u64; GRADATION_EDGES.len()];
    for r in &ratios {
        let b = GRADATION_EDGES.iter().rposition(|&e| *r >= e).unwrap_or(0);
        grad[b] += 1;
    }
    let grad_labels: Vec<String> = (0..GRADATION_EDGES.len())
        .map(|b| match GRADATION_EDGES.get(b + 1) {
            Some(hi) => format!("{}–{}", GRADATION_EDGES[b], hi),
            None => format!("≥ {}", GRADATION_EDGES[b]),
        })
        .collect();
    let g = &doc.report.gradation;
    let grad_svg = svg_bar_chart(
        &format!(
            "Gradation √area ratio of adjacent faces (mean {:.3}, p99 {:.3}, max {:.3})",
            g.mean, g.p99, g.max
        ),
        &grad_labels,
        &grad,
        "#5a9e5a",
    );

    let mut table = String::from("<table>");
    for (l, v) in doc.rows() {
        let _ = write!(
            table,
            "<tr><th>{}</th><td>{}</td></tr>",
            escape(&l),
            escape(&v)
        );
    }
    table.push_str("</table>");
    let mut problems = String::new();
    if doc.problems.is_empty() {
        problems.push_str(
            "<p>No problems: closed, manifold, no degenerate faces, no self-intersections.</p>",
        );
    } else {
        problems.push_str("<ul class=\"problems\">");
        for p in &doc.problems {
            let _ = write!(problems, "<li>{}</li>", escape(p));
        }
        problems.push_str("</ul>");
    }
    let mut cgal = String::new();
    if let Some(c) = &doc.cgal {
        let _ = write!(
            cgal,
            "<h2>CGAL {} cross-check</h2><p>{} faces, independent flags, needle ratio {}, cap angle {}° (cos {:.17}); {} faces decided by the exact fallback.</p><table><tr><th>class</th><th>ours</th><th>CGAL</th><th>disagreeing</th><th>first faces</th></tr>",
            escape(&c.cgal_version), c.faces, c.needle_ratio, c.cap_angle_deg, c.cap_cos, c.exact_fallbacks
        );
        for a in &c.classes {
            let _ = write!(
                cgal,
                "<tr><th>{}</th><td>{}</td><td>{}</td><td>{}</td><td>{:?}</td></tr>",
                escape(&a.class),
                a.ours,
                a.cgal,
                a.disagreements,
                a.first_faces
            );
        }
        cgal.push_str("</table>");
    }
    let mut tets = String::new();
    if let Some(t) = &doc.tets {
        let q = &t.quality;
        let n = q.histogram.len().max(1);
        let labels: Vec<String> = (0..n)
            .map(|b| {
                format!(
                    "{:.2}–{:.2}",
                    b as f64 / n as f64,
                    (b + 1) as f64 / n as f64
                )
            })
            .collect();
        let _ = write!(
            tets,
            "<h2>Tets</h2><p>{}: {} vertices, {} tets ({} skipped), mean ratio mean {:.4}, min {:.4}.</p>{}",
            escape(&t.path),
            t.vertex_count,
            q.tet_count,
            q.tets_skipped,
            q.mean,
            q.min,
            svg_bar_chart("Tet mean ratio: tets per bin", &labels, &q.histogram, "#a0702a")
        );
    }
    let title = format!("glomesh quality: {}", doc.mesh);
    Ok(format!(
        r#"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>body{{font-family:sans-serif;margin:24px;color:#222}}table{{border-collapse:collapse;margin:8px 0}}th,td{{border:1px solid #ccc;padding:3px 8px;text-align:left}}td{{font-family:monospace}}.problems li{{color:#b00}}img{{border:1px solid #ccc}}.charts svg{{margin-right:16px}}</style>
</head><body>
<h1>{title}</h1>
<p><img alt="mesh rendering, degenerate faces in red" width="{rw}" height="{rh}" src="data:image/png;base64,{png}"></p>
<p>3/4 view, flat shading. Red: the {red} faces that are collinear, needle (longest/shortest edge ≥ {needle}) or cap (largest angle ≥ {cap}°), each also marked by a dot at its centroid.</p>
<h2>Problems</h2>{problems}
<h2>Report</h2>{table}
<div class="charts">{s3_svg}{grad_svg}</div>
{cgal}{tets}
</body></html>
"#,
        title = escape(&title),
        rw = RENDER_WIDTH,
        rh = RENDER_HEIGHT,
        png = base64(&png),
        needle = options.needle_ratio,
        cap = options.cap_angle_deg,
    ))
}

/// Writes [`quality_html`] to `path` atomically.
pub fn write_quality_html(
    path: impl AsRef<Path>,
    doc: &QualityDocument,
    mesh: &TriMesh,
    options: &QualityOptions,
) -> Result<(), MeshError> {
    let page = quality_html(doc, mesh, options)?;
    write_atomic(path.as_ref(), page.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc4648_vectors() {
        let cases = [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ];
        for (a, b) in cases {
            assert_eq!(base64(a.as_bytes()), b);
        }
    }

    #[test]
    fn wireframe_draws_edges_dark_and_the_inside_light() {
        let mesh = TriMesh::new(
            vec![[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2]],
        );
        let (w, h) = (80usize, 60usize);
        let px = render_rgb_styled(&mesh, &[false], w as u32, h as u32, RenderStyle::Wireframe);
        let red = render_rgb_styled(&mesh, &[true], w as u32, h as u32, RenderStyle::Wireframe);
        let at = |img: &[u8], x: usize, y: usize| img[(y * w + x) * 3] as i32;
        // Darkest pixel of each row: the row through the middle crosses two edges.
        let dark = (0..w).map(|x| at(&px, x, h / 2)).min().unwrap();
        assert!(dark < 150, "edges are dark: {dark}");
        assert!(
            at(&px, w / 2, h / 2) > 190,
            "inside is light: {}",
            at(&px, w / 2, h / 2)
        );
        let row: Vec<i32> = (0..w).map(|x| at(&px, x, h / 2)).collect();
        let ink: Vec<usize> = (0..w).filter(|&x| row[x] < 200).collect();
        assert!(
            ink.len() >= 2 && ink.len() <= 8,
            "two thin edges: {ink:?} {row:?}"
        );
        let i = (h / 2 * w + ink[0]) * 3;
        let redness = i32::from(red[i]) - i32::from(red[i + 1]);
        assert!(redness > 80, "red edges: {:?}", &red[i..i + 3]);
    }

    #[test]
    fn rendering_covers_the_mesh_and_colours_highlighted_faces() {
        // One big triangle facing the viewer-ish: the centre pixel is covered.
        let mesh = TriMesh::new(
            vec![[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2]],
        );
        let grey = render_rgb(&mesh, &[false], 80, 60);
        let red = render_rgb(&mesh, &[true], 80, 60);
        let centre = (30 * 80 + 40) * 3;
        assert_eq!(&grey[0..3], &[255, 255, 255], "corner is background");
        assert!(
            grey[centre] < 250 && grey[centre + 2] > grey[centre],
            "bluish grey"
        );
        assert!(
            red[centre] > 2 * red[centre + 1],
            "red: {:?}",
            &red[centre..centre + 3]
        );
    }
}
