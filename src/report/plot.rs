//! Hand-written inline SVG charts: line plots with axes and round-number ticks, and horizontal
//! bars. (No plotting crate: these two charts are ~150 lines, and the page stays one string
//! with no fonts or rasterizer to pull in.)

use std::fmt::Write;

use crate::mesh::report_html::escape;

/// One line of a [`line_plot`].
pub struct Series<'a> {
    pub name: &'a str,
    pub color: &'a str,
    /// (x, y); non-finite points are skipped.
    pub points: Vec<(f64, f64)>,
}

/// Round-number ticks covering `[lo, hi]` (about `target` of them): steps of 1, 2 or 5 × 10^k,
/// the first at or below `lo`, the last at or above `hi`.
pub fn nice_ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) {
        return vec![0.0, 1.0];
    }
    let (lo, hi) = if hi > lo {
        (lo, hi)
    } else {
        // One value (or all equal): a unit-ish range around it.
        let pad = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        (lo - pad, lo + pad)
    };
    let raw = (hi - lo) / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).floor() as i64;
    let last = (hi / step).ceil() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

fn tick_label(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10().floor()) as usize
    };
    format!("{v:.decimals$}")
}

/// The plot area of a [`line_plot`], pixels.
#[derive(Clone, Copy)]
struct Frame {
    left: f64,
    top: f64,
    pw: f64,
    ph: f64,
    h: f64,
}

/// Grid lines, tick labels and axis labels.
fn axes(
    s: &mut String,
    f: &Frame,
    xt: &[f64],
    yt: &[f64],
    sx: &dyn Fn(f64) -> f64,
    sy: &dyn Fn(f64) -> f64,
    (x_label, y_label): (&str, &str),
) {
    let Frame {
        left,
        top,
        pw,
        ph,
        h,
    } = *f;
    let step = |t: &[f64]| if t.len() > 1 { t[1] - t[0] } else { 1.0 };
    for &x in xt {
        let _ = write!(
            s,
            r##"<line x1="{0:.1}" y1="{1}" x2="{0:.1}" y2="{2}" stroke="#eee"/><text x="{0:.1}" y="{3}" text-anchor="middle">{4}</text>"##,
            sx(x),
            top,
            top + ph,
            top + ph + 14.0,
            tick_label(x, step(xt))
        );
    }
    for &y in yt {
        let _ = write!(
            s,
            r##"<line x1="{0}" y1="{2:.1}" x2="{1}" y2="{2:.1}" stroke="#eee"/><text x="{3}" y="{4:.1}" text-anchor="end">{5}</text>"##,
            left,
            left + pw,
            sy(y),
            left - 4.0,
            sy(y) + 4.0,
            tick_label(y, step(yt))
        );
    }
    let _ = write!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">{}</text><text x="12" y="{}" text-anchor="middle" transform="rotate(-90 12 {})">{}</text>"#,
        left + pw / 2.0,
        h - 6.0,
        escape(x_label),
        top + ph / 2.0,
        top + ph / 2.0,
        escape(y_label)
    );
}

/// A line plot of `series` (each drawn as a polyline with a dot per point, so a one-point
/// curve still shows) with x and y axes, ticks and a legend.
pub fn line_plot(title: &str, x_label: &str, y_label: &str, series: &[Series<'_>]) -> String {
    let (w, h, left, right, top, bottom) = (520.0, 260.0, 56.0, 12.0, 28.0, 40.0);
    let finite = |p: &&(f64, f64)| p.0.is_finite() && p.1.is_finite();
    let all: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().filter(finite).copied())
        .collect();
    let range = |f: fn(&(f64, f64)) -> f64| {
        all.iter()
            .map(f)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            })
    };
    let (x_lo, x_hi) = range(|p| p.0);
    let (y_lo, y_hi) = range(|p| p.1);
    let xt = nice_ticks(x_lo.min(0.0), x_hi, 6);
    let yt = nice_ticks(y_lo, y_hi, 5);
    let (x0, x1) = (xt[0], xt[xt.len() - 1]);
    let (y0, y1) = (yt[0], yt[yt.len() - 1]);
    let (pw, ph) = (w - left - right, h - top - bottom);
    let sx = |x: f64| left + pw * (x - x0) / (x1 - x0);
    let sy = |y: f64| top + ph * (1.0 - (y - y0) / (y1 - y0));
    let mut s = String::new();
    let _ = write!(
        s,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="11"><text x="{}" y="16" text-anchor="middle" font-size="13">{}</text><rect x="{left}" y="{top}" width="{pw}" height="{ph}" fill="none" stroke="#999"/>"##,
        w / 2.0,
        escape(title)
    );
    let frame = Frame {
        left,
        top,
        pw,
        ph,
        h,
    };
    axes(&mut s, &frame, &xt, &yt, &sx, &sy, (x_label, y_label));
    for (k, series) in series.iter().enumerate() {
        let pts: Vec<(f64, f64)> = series.points.iter().filter(finite).copied().collect();
        let path: Vec<String> = pts
            .iter()
            .map(|&(x, y)| format!("{:.1},{:.1}", sx(x), sy(y)))
            .collect();
        let color = escape(series.color);
        let _ = write!(
            s,
            r#"<polyline points="{}" fill="none" stroke="{color}" stroke-width="1.5"/>"#,
            path.join(" ")
        );
        for &(x, y) in &pts {
            let _ = write!(
                s,
                r#"<circle cx="{:.1}" cy="{:.1}" r="2.5" fill="{color}"><title>{x}: {y:.4}</title></circle>"#,
                sx(x),
                sy(y)
            );
        }
        let ly = top + 14.0 + 14.0 * k as f64;
        let _ = write!(
            s,
            r#"<rect x="{}" y="{}" width="10" height="3" fill="{color}"/><text x="{}" y="{}">{}</text>"#,
            left + 8.0,
            ly - 4.0,
            left + 22.0,
            ly,
            escape(series.name)
        );
    }
    s.push_str("</svg>");
    s
}

/// Horizontal bars, one per `(label, value)`, labelled with `value` and `unit`; `None` values
/// get no bar and the text "–".
pub fn hbar_chart(title: &str, rows: &[(String, Option<f64>)], unit: &str) -> String {
    let (w, left, bar_h, top) = (520.0, 110.0, 20.0, 28.0);
    let h = top + bar_h * rows.len() as f64 + 8.0;
    let max = rows
        .iter()
        .filter_map(|r| r.1)
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let pw = w - left - 90.0;
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="11"><text x="{}" y="16" text-anchor="middle" font-size="13">{}</text>"#,
        w / 2.0,
        escape(title)
    );
    for (i, (label, value)) in rows.iter().enumerate() {
        let y = top + bar_h * i as f64;
        let _ = write!(
            s,
            r#"<text x="{}" y="{:.1}" text-anchor="end">{}</text>"#,
            left - 6.0,
            y + 14.0,
            escape(label)
        );
        let (len, text) = match value {
            Some(v) if v.is_finite() => (pw * (v / max).max(0.0), format!("{v:.1} {unit}")),
            _ => (0.0, "–".to_string()),
        };
        let _ = write!(
            s,
            r##"<rect x="{left}" y="{:.1}" width="{len:.1}" height="{}" fill="#4a78c2"/><text x="{:.1}" y="{:.1}">{}</text>"##,
            y + 3.0,
            bar_h - 6.0,
            left + len + 5.0,
            y + 14.0,
            escape(&text)
        );
    }
    s.push_str("</svg>");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        let t = nice_ticks(0.3, 9.2, 5);
        assert_eq!(t, vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        let t = nice_ticks(10.29, 10.29, 5);
        assert!(t[0] <= 10.29 && *t.last().unwrap() >= 10.29 && t.len() >= 2);
        let t = nice_ticks(0.0, 3000.0, 6);
        assert_eq!(t, vec![0.0, 500.0, 1000.0, 1500.0, 2000.0, 2500.0, 3000.0]);
        assert_eq!(nice_ticks(f64::NAN, 1.0, 5), vec![0.0, 1.0]);
    }

    #[test]
    fn line_plot_places_points_inside_the_frame() {
        let svg = line_plot(
            "t",
            "step",
            "dB",
            &[Series {
                name: "psnr",
                color: "#f00",
                points: vec![(0.0, 5.0), (500.0, 10.0), (1000.0, f64::NAN)],
            }],
        );
        assert_eq!(
            svg.matches("<circle").count(),
            2,
            "the NaN point is skipped"
        );
        // x = 0 sits on the left frame edge, x = 500 half-way along the 0..500 tick range.
        assert!(svg.contains(r#"<circle cx="56.0""#), "{svg}");
        assert!(svg.contains(r#"<circle cx="508.0""#), "{svg}");
    }

    #[test]
    fn bars_scale_to_the_largest_and_mark_missing() {
        let svg = hbar_chart(
            "t",
            &[
                ("a".into(), Some(10.0)),
                ("b".into(), Some(5.0)),
                ("c".into(), None),
            ],
            "s",
        );
        assert!(svg.contains(r#"width="320.0""#) && svg.contains(r#"width="160.0""#));
        assert!(svg.contains("10.0 s") && svg.contains(">–<"));
    }
}
