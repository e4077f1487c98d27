//! COLMAP databases: files cut or garbled below SQLite, and tables whose rows SQLite reads but
//! COLMAP's layout does not allow (blob sizes, shapes, ids, configs).

use std::path::{Path, PathBuf};

use super::harness::{lund, Case, Scratch};
use crate::args;

fn db() -> PathBuf {
    lund().join("database.db")
}

/// `pair_id` of COLMAP for images `a < b`.
fn pair(a: i64, b: i64) -> i64 {
    a * 2_147_483_647 + b
}

/// A copy of lund-mini's database changed by `sql`.
fn with_sql(s: &Scratch, name: &str, sql: &str) -> PathBuf {
    let path = s.path(name);
    std::fs::copy(db(), &path).unwrap();
    let conn = rusqlite::Connection::open(&path).unwrap();
    conn.execute_batch(sql).unwrap();
    drop(conn);
    path
}

fn with_bytes(s: &Scratch, name: &str, edit: impl FnOnce(Vec<u8>) -> Vec<u8>) -> PathBuf {
    s.file(name, edit(std::fs::read(db()).unwrap()))
}

pub fn cases(s: &Scratch) -> Vec<Case> {
    let mut cases = Vec::new();
    let mut sfm = |name: &str, db: &Path, expect: &[&str]| {
        let out = s.out();
        let file = db.file_name().unwrap().to_string_lossy().into_owned();
        let mut expect = expect.to_vec();
        expect.insert(0, &file);
        cases.push(
            Case::new(
                format!("db {name}, sfm"),
                args!["sfm", "--database", db, "--output", out],
                &expect,
            )
            .keep(&out),
        );
    };
    let len = std::fs::metadata(db()).unwrap().len() as usize;
    for (name, cut, expect) in [
        ("empty", 0, "empty file"),
        ("cut at 50", 50, "shorter than an SQLite header"),
        ("cut at 4096", 4096, "truncated"),
        ("cut half way", len / 2, "truncated"),
        ("one byte short", len - 1, "truncated"),
    ] {
        let path = with_bytes(s, &format!("cut-{cut}.db"), |b| b[..cut].to_vec());
        sfm(name, &path, &[expect]);
    }
    let text = s.file("text.db", "this is not a database\n".repeat(10));
    sfm("a text file", &text, &["no SQLite magic string"]);
    // A garbled page in the middle: SQLite sees a corrupt b-tree.
    let garbled = with_bytes(s, "garbled.db", |mut b| {
        let page = 4096 * 3;
        for (k, v) in b[page..page + 4096].iter_mut().enumerate() {
            *v = (k * 37 % 251) as u8;
        }
        b
    });
    sfm("a garbled page", &garbled, &["malformed"]);
    for table in ["cameras", "images", "keypoints", "two_view_geometries"] {
        let path = with_sql(
            s,
            &format!("no-table-{table}.db"),
            &format!("DROP TABLE {table};"),
        );
        sfm(&format!("no table {table}"), &path, &["table", table]);
    }
    let rows = [
        (
            "keypoints blob short",
            "UPDATE keypoints SET data = substr(data, 1, 100) WHERE image_id = 3;",
            vec!["table keypoints, image_id 3"],
        ),
        (
            "keypoints with 3 columns",
            "UPDATE keypoints SET cols = 3 WHERE image_id = 2;",
            vec!["table keypoints, image_id 2", "3"],
        ),
        (
            "keypoints rows negative",
            "UPDATE keypoints SET rows = -5 WHERE image_id = 4;",
            vec!["table keypoints, image_id 4", "-5"],
        ),
        (
            "keypoints data NULL",
            "UPDATE keypoints SET data = NULL WHERE image_id = 5;",
            vec!["table keypoints, image_id 5"],
        ),
        (
            "keypoints rows as text",
            "UPDATE keypoints SET rows = 'many' WHERE image_id = 6;",
            vec!["table keypoints, image_id 6"],
        ),
        (
            "image on a missing camera",
            "PRAGMA foreign_keys = OFF; UPDATE images SET camera_id = 99 WHERE image_id = 7;",
            vec!["image 7 uses camera 99, which the cameras table lacks"],
        ),
        (
            "camera model id 99",
            "UPDATE cameras SET model = 99;",
            vec!["table cameras, camera_id 1", "99"],
        ),
        (
            "camera params 3 bytes",
            "UPDATE cameras SET params = x'010203';",
            vec!["table cameras, camera_id 1", "params"],
        ),
        (
            "camera width negative",
            "UPDATE cameras SET width = -512;",
            vec!["table cameras, camera_id 1", "-512"],
        ),
        (
            "image name empty",
            "UPDATE images SET name = '' WHERE image_id = 8;",
            vec!["table images, image_id 8", "name \"\" is empty"],
        ),
        (
            "no images",
            "DELETE FROM images;",
            vec!["a keypoints row names image 1, which the images table lacks"],
        ),
        (
            "no pairs at all",
            "DELETE FROM two_view_geometries; DELETE FROM matches;",
            vec!["view graph is empty"],
        ),
    ];
    for (name, sql, expect) in rows {
        let path = with_sql(s, &format!("{}.db", name.replace(' ', "-")), sql);
        sfm(name, &path, &expect);
    }
    let p12 = pair(1, 2);
    let geometry_rows = [
        (
            "verified matches blob short",
            format!(
                "UPDATE two_view_geometries SET data = substr(data, 1, 12) WHERE pair_id = {p12};"
            ),
            vec!["table two_view_geometries", &*format!("pair_id {p12}")]
                .into_iter()
                .map(String::from)
                .collect::<Vec<_>>(),
        ),
        (
            "verified match index out of range",
            format!(
                "UPDATE two_view_geometries SET data = CAST(x'a0860100' || substr(data, 5) \
                 AS BLOB) WHERE pair_id = {p12};"
            ),
            vec![
                "table two_view_geometries, pair (1, 2): match (100000,".into(),
                "is out of range".into(),
            ],
        ),
        (
            "verified matches rows huge",
            format!("UPDATE two_view_geometries SET rows = 1000000000 WHERE pair_id = {p12};"),
            vec![format!("pair_id {p12}")],
        ),
        (
            "geometry config 99",
            format!("UPDATE two_view_geometries SET config = 99 WHERE pair_id = {p12};"),
            vec![format!("pair_id {p12}"), "config".into()],
        ),
        (
            "a self pair",
            format!(
                "UPDATE two_view_geometries SET pair_id = {} WHERE pair_id = {p12};",
                pair(2, 2)
            ),
            vec![
                format!("pair_id {}", pair(2, 2)),
                "pairs image 2 with itself".into(),
            ],
        ),
        (
            "a pair with a missing image",
            format!(
                "UPDATE two_view_geometries SET pair_id = {} WHERE pair_id = {p12};",
                pair(2, 999)
            ),
            vec!["a two_view_geometries row names image 999, which the images table lacks".into()],
        ),
    ];
    for (name, sql, expect) in geometry_rows {
        let path = with_sql(s, &format!("{}.db", name.replace(' ', "-")), &sql);
        let expect: Vec<&str> = expect.iter().map(String::as_str).collect();
        sfm(name, &path, &expect);
    }
    // Other commands on the same databases.
    let out = s.out();
    let model = lund().join("sparse/0");
    let short = s.path("keypoints-blob-short.db");
    cases.push(
        Case::new(
            "db keypoints blob short, triangulate",
            args![
                "triangulate",
                "--database",
                short,
                "--model",
                model,
                "--output",
                out
            ],
            &["keypoints-blob-short.db", "table keypoints, image_id 3"],
        )
        .keep(&out),
    );
    cases.push(Case::new(
        "db cut half way, colmap-info",
        args!["colmap-info", s.path(&format!("cut-{}.db", len / 2))],
        &["truncated"],
    ));
    cases.push(Case::new(
        "db camera model 99, colmap-info",
        args!["colmap-info", s.path("camera-model-id-99.db")],
        &["camera-model-id-99.db", "99"],
    ));
    for (name, file) in [
        ("no table keypoints", "no-table-keypoints.db"),
        ("keypoints with 3 columns", "keypoints-with-3-columns.db"),
        ("text file", "text.db"),
    ] {
        cases.push(Case::new(
            format!("db {name}, compare-colmap"),
            args![
                "compare-colmap",
                "--database",
                s.path(file),
                "--images",
                lund().join("images")
            ],
            &[file],
        ));
    }
    cases.push(Case::new(
        "db missing, sfm",
        args!["sfm", "--database", s.path("none.db"), "--output", s.out()],
        &["none.db", "no such file"],
    ));
    // Not "no such file" when there is one: a symlink loop, a device.
    let looped = s.path("loop.db");
    std::os::unix::fs::symlink(&looped, &looped).unwrap();
    cases.push(Case::new(
        "db a symlink loop, sfm",
        args!["sfm", "--database", looped, "--output", s.out()],
        &["loop.db", "symbolic links"],
    ));
    cases.push(Case::new(
        "db a symlink loop, colmap-info",
        args!["colmap-info", looped],
        &["loop.db", "symbolic links"],
    ));
    cases.push(
        Case::new(
            "db is /dev/zero, colmap-info",
            args!["colmap-info", "/dev/zero"],
            &["/dev/zero", "is not a regular file"],
        )
        .vm_limit(1 << 20),
    );
    cases
}
