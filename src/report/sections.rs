//! The page's sections, each an HTML fragment `<section id=...>`.

use std::fmt::Write;

use super::data::{StageTime, TrainMetrics};
use super::plot::{hbar_chart, line_plot, Series};
use super::views::{HeldOutView, Picture};
use crate::mesh::report::QualityDocument;
use crate::mesh::report_html::escape;

fn img(p: &Picture, alt: &str) -> String {
    format!(
        r#"<img alt="{}" width="{}" height="{}" src="{}">"#,
        escape(alt),
        p.width,
        p.height,
        p.uri
    )
}

fn figure(p: &Picture, alt: &str, caption: &str) -> String {
    format!(
        "<figure>{}<figcaption>{}</figcaption></figure>",
        img(p, alt),
        escape(caption)
    )
}

fn section(id: &str, title: &str, body: &str) -> String {
    format!(
        "<section id=\"{id}\"><h2>{}</h2>{body}</section>\n",
        escape(title)
    )
}

fn table(rows: &[(String, String)]) -> String {
    let mut s = String::from("<table>");
    for (l, v) in rows {
        let _ = write!(s, "<tr><th>{}</th><td>{}</td></tr>", escape(l), escape(v));
    }
    s.push_str("</table>");
    s
}

pub fn inputs(thumbs: &[(String, Picture)], total: usize) -> String {
    let mut body = format!(
        "<p>{total} photos{}.</p><div class=\"grid\">",
        if thumbs.len() < total {
            format!(", {} of them shown", thumbs.len())
        } else {
            String::new()
        }
    );
    for (name, pic) in thumbs {
        body.push_str(&figure(pic, name, name));
    }
    body.push_str("</div>");
    section("inputs", "Input photos", &body)
}

pub fn cameras(
    top: &str,
    side: &str,
    cameras: usize,
    held_out: usize,
    points: usize,
    shown: usize,
) -> String {
    let body = format!(
        "<p>{cameras} registered cameras (blue: training, orange: the {held_out} held out; the \
         tick points along the viewing direction) and {points} sparse points ({shown} drawn, \
         in their colours), from the trained model. Up is the cameras' mean image-up.</p>\
         <div class=\"grid\">{top}{side}</div>"
    );
    section("cameras", "Cameras and sparse points", &body)
}

fn psnr_caption(metrics: &TrainMetrics, name: &str) -> String {
    match metrics.held_out.of(name) {
        Some((psnr, ssim)) => format!("{name}: PSNR {psnr:.2} dB, SSIM {ssim:.3}"),
        None => name.to_string(),
    }
}

pub fn held_out(
    views: &[HeldOutView],
    metrics: &TrainMetrics,
    total: usize,
    every: usize,
) -> String {
    let mut body = format!(
        "<p>{total} held-out views (every {}th image by name never trains the splats){}: the \
         photo as training saw it (undistorted, downscaled) beside the splats rendered from the \
         trained pose at the training resolution. PSNR and SSIM from training's final \
         evaluation.</p>",
        every,
        if views.len() < total {
            format!(", {} shown", views.len())
        } else {
            String::new()
        }
    );
    body.push_str("<div class=\"grid\">");
    for v in views {
        let _ = write!(
            body,
            "{}{}",
            figure(
                &v.photo,
                &format!("photo {}", v.name),
                &psnr_caption(metrics, &v.name)
            ),
            figure(
                &v.render,
                &format!("render {}", v.name),
                &format!("render (coverage {:.0}%)", 100.0 * v.coverage)
            )
        );
    }
    body.push_str("</div>");
    section("held-out", "Held-out photos and renders", &body)
}

pub fn depth_normals(views: &[HeldOutView]) -> String {
    let mut body = String::from(
        "<p>Median depth (near blue to far red, 2–98% of the covered pixels' depths) and \
         camera-frame normals (0.5·n + 0.5 as RGB) of the held-out views; black: not covered.</p>",
    );
    body.push_str("<div class=\"grid\">");
    for v in views {
        let _ = write!(
            body,
            "{}{}",
            figure(
                &v.depth,
                &format!("depth {}", v.name),
                &format!("{} depth", v.name)
            ),
            figure(
                &v.normal,
                &format!("normals {}", v.name),
                &format!("{} normals", v.name)
            )
        );
    }
    body.push_str("</div>");
    section("depth-normals", "Depth and normal maps", &body)
}

pub fn mesh(shaded: &Picture, wire: &Picture, doc: &QualityDocument, red: usize) -> String {
    let r = &doc.report;
    let d = &r.degenerate;
    let body = format!(
        "<p>{} vertices, {} faces; 3/4 view. Red: the {red} degenerate faces (collinear {}, \
         needle {} with longest/shortest edge ≥ {}, cap {} with an angle ≥ {}°), each also \
         dotted at its centroid.</p><div class=\"grid\">{}{}</div>",
        r.vertex_count,
        r.face_count,
        d.collinear,
        d.needle,
        d.needle_ratio,
        d.cap,
        d.cap_angle_deg,
        figure(shaded, "mesh, shaded", "shaded"),
        figure(wire, "mesh, wireframe", "wireframe")
    );
    section("mesh", "Mesh", &body)
}

pub fn curves(m: &TrainMetrics) -> String {
    let psnr: Vec<(f64, f64)> = m
        .held_out_curve
        .iter()
        .map(|p| (f64::from(p.step), p.mean_psnr))
        .collect();
    let ssim: Vec<(f64, f64)> = m
        .held_out_curve
        .iter()
        .map(|p| (f64::from(p.step), p.mean_ssim))
        .collect();
    let mut body = String::from("<div class=\"grid\">");
    body.push_str(&line_plot(
        "Held-out PSNR",
        "step",
        "dB",
        &[Series {
            name: "mean PSNR",
            color: "#1f4fbf",
            points: psnr,
        }],
    ));
    body.push_str(&line_plot(
        "Held-out SSIM",
        "step",
        "SSIM",
        &[Series {
            name: "mean SSIM",
            color: "#2a8a3a",
            points: ssim,
        }],
    ));
    if !m.loss_curve.is_empty() {
        let loss = m
            .loss_curve
            .iter()
            .map(|p| (f64::from(p.step), p.loss))
            .collect();
        body.push_str(&line_plot(
            "Training loss",
            "step",
            "loss",
            &[Series {
                name: "L1 + D-SSIM",
                color: "#b03030",
                points: loss,
            }],
        ));
    }
    body.push_str("</div>");
    let _ = write!(
        body,
        "<p>{} held-out evaluations (every <code>eval_every</code> steps and at the end).{}</p>",
        m.held_out_curve.len(),
        if m.loss_curve.is_empty() {
            match m.final_loss {
                Some(l) => format!(
                    " metrics.json records no per-step loss; the final training loss is {l:.4}."
                ),
                None => " metrics.json records no training loss.".to_string(),
            }
        } else {
            String::new()
        }
    );
    section("curves", "Loss and PSNR curves", &body)
}

pub fn quality(doc: &QualityDocument) -> String {
    let mut body = table(&doc.rows());
    if doc.problems.is_empty() {
        body.push_str("<p>No problems: closed, manifold, no degenerate faces.</p>");
    } else {
        body.push_str("<ul class=\"problems\">");
        for p in &doc.problems {
            let _ = write!(body, "<li>{}</li>", escape(p));
        }
        body.push_str("</ul>");
    }
    section("quality", "Mesh quality", &body)
}

/// The seconds of each phase in `phases` (numbers, and `{name, seconds}` lists as `name`).
fn phase_rows(phases: &serde_json::Value) -> Vec<(String, String)> {
    let mut rows = Vec::new();
    let Some(map) = phases.as_object() else {
        return rows;
    };
    for (key, value) in map {
        if let Some(s) = value.as_f64() {
            rows.push((format!("phase {key}"), format!("{s:.2} s")));
        } else if let Some(list) = value.as_array() {
            for item in list {
                if let (Some(n), Some(s)) = (item["name"].as_str(), item["seconds"].as_f64()) {
                    rows.push((format!("phase {key}: {n}"), format!("{s:.2} s")));
                }
            }
        }
    }
    rows
}

pub fn training(m: &TrainMetrics) -> String {
    let mut rows = vec![
        ("steps".to_string(), m.steps.to_string()),
        (
            "resumed from step".to_string(),
            m.resumed_from_step
                .map_or("–".to_string(), |s| s.to_string()),
        ),
        (
            "wall time".to_string(),
            format!(
                "{:.1} s ({:.2} steps/s)",
                m.wall_seconds, m.steps_per_second
            ),
        ),
        (
            "evaluations".to_string(),
            format!("{:.1} s", m.evaluation_seconds),
        ),
        ("Gaussians".to_string(), m.num_gaussians.to_string()),
        ("training views".to_string(), m.num_train_views.to_string()),
        (
            "held-out views".to_string(),
            m.held_out.views.len().to_string(),
        ),
        (
            "held-out PSNR".to_string(),
            format!("{:.2} dB", m.held_out.mean_psnr),
        ),
        (
            "held-out SSIM".to_string(),
            format!("{:.4}", m.held_out.mean_ssim),
        ),
        (
            "final loss".to_string(),
            m.final_loss.map_or("–".to_string(), |l| format!("{l:.4}")),
        ),
        ("adapter".to_string(), m.adapter.clone()),
    ];
    rows.extend(phase_rows(&m.phases));
    section("training", "Training metrics", &table(&rows))
}

pub fn stages(times: &[StageTime]) -> String {
    let rows: Vec<(String, Option<f64>)> =
        times.iter().map(|t| (t.stage.clone(), t.seconds)).collect();
    let total: f64 = times.iter().filter_map(|t| t.seconds).sum();
    let body = format!(
        "{}<p>Wall time of each stage's last run (its manifest.json); {total:.1} s in all. A \
         stage without a manifest did not finish (–).</p>",
        hbar_chart("Time per stage", &rows, "s")
    );
    section("stages", "Time per stage", &body)
}

/// `report_process_mib`: the peak resident memory of the process writing the report.
pub fn memory(m: &TrainMetrics, report_process_mib: f64) -> String {
    let rows = vec![
        (
            "training: peak".to_string(),
            format!("{:.0} MiB", m.peak_rss_mib),
        ),
        (
            "training: before the trainer was built".to_string(),
            format!("{:.0} MiB", m.peak_rss_before_training_mib),
        ),
        (
            "process writing this report: peak".to_string(),
            format!("{report_process_mib:.0} MiB"),
        ),
    ];
    let body = format!(
        "{}<p>Peak resident memory (on lavapipe the GPU buffers live there too). Training's is \
         from 03-train's metrics.json: the process that trained, up to the end of training \
         (with <code>glomesh reconstruct</code>, the features and SfM stages before it too: path \
         F's networks run in that process, COLMAP's SIFT (path A) in its own). The report writer's covers the mesh stage when the pipeline writes the \
         report, only the report under <code>glomesh report</code>.</p>",
        table(&rows)
    );
    section("memory", "Peak memory", &body)
}

/// `02-sfm/compare-colmap.json` (`reconstruct --compare-colmap`) as a table: our mapper beside
/// COLMAP's, and how far apart their poses are.
pub fn colmap_comparison(c: &serde_json::Value) -> String {
    let stat = |mapper: &str, key: &str| -> String {
        match &c[mapper]["stats"][key] {
            serde_json::Value::Null => "–".into(),
            v if v.is_f64() => format!("{:.3}", v.as_f64().unwrap_or(f64::NAN)),
            v => v.to_string(),
        }
    };
    let mut body =
        String::from("<table><tr><th></th><th>glomesh sfm</th><th>colmap mapper</th></tr>");
    let wall = |mapper: &str| {
        c[mapper]["wall_seconds"]
            .as_f64()
            .map_or("–".into(), |s| format!("{s:.2} s"))
    };
    let mut rows: Vec<(String, String, String)> = [
        "registered_images",
        "points",
        "observations",
        "mean_track_length",
        "mean_reprojection_error_px",
    ]
    .iter()
    .map(|k| (k.replace('_', " "), stat("ours", k), stat("colmap", k)))
    .collect();
    rows.push(("wall time".into(), wall("ours"), wall("colmap")));
    for (label, ours, colmap) in rows {
        let _ = write!(
            body,
            "<tr><th>{}</th><td>{}</td><td>{}</td></tr>",
            escape(&label),
            escape(&ours),
            escape(&colmap)
        );
    }
    body.push_str("</table>");
    let r = &c["ours_vs_colmap"]["rotation_error_deg"];
    let line = match (r["mean"].as_f64(), r["max"].as_f64()) {
        (Some(mean), Some(max)) => format!(
            "Our poses against COLMAP's on {} common images: rotation error {mean:.3}° mean, \
             {max:.3}° max; COLMAP's mapper took {:.1}× our time.",
            c["ours_vs_colmap"]["matched_images"],
            c["speedup"].as_f64().unwrap_or(f64::NAN)
        ),
        _ => match c["colmap_failure"]["reason"].as_str() {
            Some(reason) => format!("COLMAP's mapper made no model: {reason}."),
            None => "The two models share too few images to compare their poses.".into(),
        },
    };
    let _ = write!(body, "<p>{}</p>", escape(&line));
    section("colmap", "SfM against COLMAP", &body)
}
