//! `glomesh report`: RUN/report.html of a small reconstruct run (lund-mini, 30 steps) is one
//! self-contained page: every section present, every picture an embedded PNG or JPEG that
//! decodes at its stated size, nothing loaded from elsewhere; and, where Chromium is installed,
//! a headless browser decodes every picture and paints a page that is not blank.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// Tests sharing the run directory; the last to finish removes it.
const USERS: usize = 2;
static FINISHED: AtomicUsize = AtomicUsize::new(0);
static RUN: OnceLock<Result<PathBuf, String>> = OnceLock::new();

fn root_dir() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("report-{}", std::process::id()))
}

/// One test is done with the run directory.
fn finish() {
    if FINISHED.fetch_add(1, Ordering::SeqCst) + 1 == USERS {
        let _ = std::fs::remove_dir_all(root_dir());
    }
}

struct RunGuard;

impl Drop for RunGuard {
    fn drop(&mut self) {
        finish();
    }
}

fn glomesh(args: &[&str]) -> Result<std::process::Output, String> {
    let runtime = tempfile::tempdir().map_err(|e| e.to_string())?;
    Command::new(env!("CARGO_BIN_EXE_glomesh"))
        .args(args)
        .env("XDG_RUNTIME_DIR", runtime.path())
        .output()
        .map_err(|e| e.to_string())
}

fn check(out: std::process::Output, what: &str) -> Result<String, String> {
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    } else {
        Err(format!("{what}: {}", String::from_utf8_lossy(&out.stderr)))
    }
}

/// Reconstructs lund-mini once (≈ 20 s) and writes its report; the run directory.
fn build_run() -> Result<PathBuf, String> {
    let root = root_dir();
    let _ = std::fs::remove_dir_all(&root);
    let run = root.join("run");
    let images = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini/images");
    let (images, run_s) = (images.to_str().unwrap_or(""), run.to_str().unwrap_or(""));
    let reconstruct = [
        "reconstruct",
        images,
        "--output",
        run_s,
        "--quality",
        "preview",
        "--steps",
        "30",
    ];
    check(glomesh(&reconstruct)?, "reconstruct")?;
    let stdout = check(
        glomesh(&["report", "--run", run_s, "--images", images])?,
        "report",
    )?;
    let page = run.join("report.html");
    if !stdout.contains(page.to_str().unwrap_or("?")) {
        return Err(format!("report did not print its path: {stdout}"));
    }
    Ok(run)
}

fn shared_run() -> (PathBuf, RunGuard) {
    let run = RUN.get_or_init(build_run).clone();
    let guard = RunGuard;
    (run.unwrap_or_else(|e| panic!("{e}")), guard)
}

fn base64_decode(text: &str) -> Vec<u8> {
    let value = |c: u8| match c {
        b'A'..=b'Z' => Some(c - b'A'),
        b'a'..=b'z' => Some(c - b'a' + 26),
        b'0'..=b'9' => Some(c - b'0' + 52),
        b'+' => Some(62),
        b'/' => Some(63),
        _ => None,
    };
    let digits: Vec<u8> = text.bytes().map_while(value).collect();
    assert_eq!(
        digits.len() + text.bytes().filter(|&b| b == b'=').count(),
        text.len(),
        "base64 holds only the alphabet and padding"
    );
    digits
        .chunks(4)
        .flat_map(|c| {
            let n = c.iter().fold(0u32, |n, &d| (n << 6) | u32::from(d)) << (6 * (4 - c.len()));
            let bytes = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
            bytes.into_iter().take(c.len().saturating_sub(1))
        })
        .collect()
}

/// The value of attribute `name` in the tag text `tag`.
fn attribute<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let start = tag.find(&format!(" {name}=\""))? + name.len() + 3;
    let end = tag[start..].find('"')? + start;
    Some(&tag[start..end])
}

/// The text of `<section id="ID">…</section>`.
fn section<'a>(page: &'a str, id: &str) -> &'a str {
    let start = page
        .find(&format!("<section id=\"{id}\">"))
        .unwrap_or_else(|| panic!("no section {id}"));
    let end = page[start..].find("</section>").expect("section closes") + start;
    &page[start..end]
}

/// The `<img>` tag text `tag` holds an embedded PNG or JPEG that decodes at its stated size.
fn check_picture(tag: &str) {
    let src = attribute(tag, "src").expect("img has src");
    let (mime, data) = src
        .strip_prefix("data:image/png;base64,")
        .map(|d| ("png", d))
        .or_else(|| {
            src.strip_prefix("data:image/jpeg;base64,")
                .map(|d| ("jpeg", d))
        })
        .unwrap_or_else(|| panic!("not an embedded PNG/JPEG: {}", &src[..src.len().min(40)]));
    let bytes = base64_decode(data);
    let magic: &[u8] = if mime == "png" {
        b"\x89PNG"
    } else {
        b"\xff\xd8\xff"
    };
    assert!(bytes.starts_with(magic), "{mime} magic");
    let img = image::load_from_memory(&bytes).expect("picture decodes");
    assert!(img.width() > 0 && img.height() > 0);
    let size = |a| attribute(tag, a).and_then(|v| v.parse::<u32>().ok());
    assert_eq!(
        (size("width"), size("height")),
        (Some(img.width()), Some(img.height()))
    );
    assert!(img.width() <= 520, "lean: {} px wide", img.width());
}

#[test]
fn report_has_every_section_and_only_embedded_pictures_that_decode() {
    let (run, _guard) = shared_run();
    let page = std::fs::read_to_string(run.join("report.html")).expect("report.html");
    let ids = [
        "summary",
        "inputs",
        "cameras",
        "held-out",
        "depth-normals",
        "mesh",
        "curves",
        "quality",
        "training",
        "stages",
        "memory",
    ];
    assert_eq!(ids, glomesh::report::SECTION_IDS);
    for id in ids {
        assert_eq!(
            page.matches(&format!("<section id=\"{id}\">")).count(),
            1,
            "section {id}"
        );
    }
    let tags: Vec<&str> = page
        .match_indices("<img ")
        .map(|(i, _)| &page[i..i + page[i..].find('>').expect("tag closes")])
        .collect();
    for tag in &tags {
        check_picture(tag);
    }
    // lund-mini: 12 photos; held out every 8th by name: 01.jpg and 09.jpg.
    let count = |id| section(&page, id).matches("<img ").count();
    assert_eq!(count("inputs"), 12);
    assert_eq!(count("held-out"), 4, "two photos, two renders");
    assert_eq!(count("depth-normals"), 4);
    assert_eq!(count("mesh"), 2, "shaded and wireframe");
    assert_eq!(tags.len(), 22, "no other pictures");
    let held_out = section(&page, "held-out");
    assert!(
        held_out.contains("01.jpg: PSNR") && held_out.contains("09.jpg: PSNR"),
        "{held_out}"
    );
    assert!(
        section(&page, "inputs").contains("width=\"160\""),
        "thumbnails 160 px"
    );
    assert_eq!(
        section(&page, "cameras").matches("<svg").count(),
        2,
        "above and side"
    );
    assert!(
        section(&page, "cameras").matches("<circle").count() > 12 + 50,
        "cameras and points"
    );
    assert!(section(&page, "curves").matches("<svg").count() >= 2);
    for stage in ["01-features", "02-sfm", "03-train", "04-mesh"] {
        assert!(section(&page, "stages").contains(stage), "{stage}");
    }
    assert!(section(&page, "quality").contains("faces"), "quality table");
    assert!(section(&page, "memory").contains("MiB"));
    // Nothing from elsewhere: no external source, stylesheet or script file.
    for external in ["src=\"http", "<link", "<script src", "url(", "@import"] {
        assert!(!page.contains(external), "external reference {external}");
    }
    let size = page.len();
    println!("report.html: {size} bytes");
    assert!(size < 2_000_000, "lean page: {size} bytes");
}

/// `program` on PATH.
fn on_path(program: &str) -> Option<PathBuf> {
    std::env::split_paths(&std::env::var_os("PATH")?)
        .map(|dir| dir.join(program))
        .find(|p| p.is_file())
}

/// Runs `command` to its end or `limit`, whichever is first; its stdout.
fn run_with_limit(mut command: Command, limit: Duration) -> String {
    let mut child = command
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("chromium starts");
    let mut stdout = child.stdout.take().expect("stdout");
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = std::io::Read::read_to_string(&mut stdout, &mut text);
        text
    });
    let start = Instant::now();
    while child.try_wait().expect("wait").is_none() {
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("chromium ran past {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    reader.join().unwrap_or_default()
}

fn chromium(exe: &Path, profile: &Path, args: &[&str]) -> Command {
    let mut command = Command::new(exe);
    // Root (CI) needs --no-sandbox; a profile of its own keeps runs apart.
    command
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args);
    command
}

#[test]
fn chromium_decodes_every_picture_and_paints_a_page() {
    let Some(exe) = on_path("chromium") else {
        println!("skipped: no `chromium` on PATH (Debian: apt-get install chromium)");
        finish();
        return;
    };
    let (run, _guard) = shared_run();
    let page = run.join("report.html");
    let url = format!("file://{}", page.display());
    let dom = run_with_limit(
        chromium(&exe, &root_dir().join("profile-dom"), &["--dump-dom", &url]),
        Duration::from_secs(90),
    );
    let marker = dom
        .find("data-images=\"")
        .map(|i| &dom[i + 13..i + 13 + dom[i + 13..].find('"').unwrap_or(0)])
        .unwrap_or_else(|| {
            panic!(
                "no data-images in the DOM dump: {}",
                &dom[..dom.len().min(300)]
            )
        });
    let (ok, total) = marker.split_once('/').expect("decoded/total");
    assert_eq!(ok, total, "pictures decoded by Chromium: {marker}");
    assert_eq!(total, "22");
    let shot = run.join("screenshot.png");
    let arg = format!("--screenshot={}", shot.display());
    run_with_limit(
        chromium(
            &exe,
            &root_dir().join("profile-shot"),
            &[&arg, "--window-size=1200,3000", &url],
        ),
        Duration::from_secs(90),
    );
    let img = image::open(&shot).expect("screenshot PNG").to_luma8();
    assert_eq!(img.dimensions(), (1200, 3000));
    let n = f64::from(img.width() * img.height());
    let mean = img.pixels().map(|p| f64::from(p[0])).sum::<f64>() / n;
    let var = img
        .pixels()
        .map(|p| (f64::from(p[0]) - mean).powi(2))
        .sum::<f64>()
        / n;
    let inked = img.pixels().filter(|p| p[0] < 200).count() as f64 / n;
    println!(
        "screenshot: mean {mean:.1}, variance {var:.1}, {:.1}% dark pixels",
        100.0 * inked
    );
    assert!(
        var > 200.0 && inked > 0.05,
        "blank page: variance {var:.1}, dark {inked:.3}"
    );
}
