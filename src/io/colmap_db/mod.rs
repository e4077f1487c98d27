//! COLMAP 3.8 `database.db`: read (read-only) and write the cameras, images, keypoints,
//! descriptors, matches and two-view geometries tables (SPEC §1).
//!
//! Blobs are little-endian arrays: params f64, keypoints f32 rows×cols, descriptors u8 rows×128,
//! matches u32 rows×2, F/E/H f64 3×3 row-major, qvec f64×4 (w,x,y,z), tvec f64×3.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};
use rusqlite::{Connection, OpenFlags, OptionalExtension};

use crate::camera::{Camera, CameraError, CameraModel};
use crate::ids::{CameraId, ImageId};

mod rows;
mod writer;
pub use rows::{
    DbCamera, DbCounts, DbImage, Descriptors, Keypoints, PairMatches, TwoViewConfig,
    TwoViewGeometry,
};
pub use writer::DatabaseWriter;

/// COLMAP's `kMaxNumImages`: the multiplier in `pair_id = MAX_IMAGE_ID·id1 + id2`.
pub const MAX_IMAGE_ID: u64 = 2_147_483_647;

/// `PRAGMA user_version` that COLMAP 3.8's `database_creator` sets (read from a database it made).
pub const COLMAP_USER_VERSION: i64 = 3800;

/// Descriptor length of SIFT in COLMAP.
pub const DESCRIPTOR_DIM: usize = 128;

/// The tables a COLMAP database must have.
pub const TABLES: [&str; 6] = [
    "cameras",
    "images",
    "keypoints",
    "descriptors",
    "matches",
    "two_view_geometries",
];

/// A database error, always naming the file.
#[derive(Debug, thiserror::Error)]
#[error("{}: {kind}", path.display())]
pub struct DbError {
    pub path: PathBuf,
    pub kind: DbErrorKind,
}

#[derive(Debug, thiserror::Error)]
pub enum DbErrorKind {
    #[error("no such file")]
    NotFound,
    #[error("is a directory, expected a COLMAP database file")]
    IsDirectory,
    #[error("sqlite: {0}")]
    Sqlite(#[from] rusqlite::Error),
    /// An SQLite error while reading one table (a column of the wrong type, a missing column):
    /// the message names the table and, once the row's key decoded, the row.
    #[error("table {table}{}: sqlite: {source}", row_label(*.row))]
    SqliteIn {
        table: &'static str,
        /// The key column and its value.
        row: Option<(&'static str, i64)>,
        source: rusqlite::Error,
    },
    #[error("not a COLMAP database: no table {0:?}")]
    MissingTable(&'static str),
    #[error("table {table}, {key} {id}: {what}")]
    BadRow {
        table: &'static str,
        key: &'static str,
        id: i64,
        what: String,
    },
    #[error("not an SQLite database ({0})")]
    NotSqlite(&'static str),
    #[error("truncated: the SQLite header says {expected} bytes, the file has {actual}")]
    Truncated { expected: u64, actual: u64 },
    #[error("file exists already")]
    Exists,
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

fn row_label(row: Option<(&'static str, i64)>) -> String {
    row.map(|(key, id)| format!(", {key} {id}"))
        .unwrap_or_default()
}

/// `pair_id` for two images in either order (COLMAP puts the smaller id first).
pub fn pair_id(a: ImageId, b: ImageId) -> u64 {
    let (lo, hi) = if a.0 <= b.0 { (a, b) } else { (b, a) };
    MAX_IMAGE_ID * u64::from(lo.0) + u64::from(hi.0)
}

/// The two image ids of a `pair_id`, smaller first.
pub fn image_ids_from_pair_id(pair_id: u64) -> (ImageId, ImageId) {
    let id2 = pair_id % MAX_IMAGE_ID;
    let id1 = pair_id / MAX_IMAGE_ID;
    // Both are < 2^31 for any pair_id < 2^62; larger values cannot come from pair_id().
    (
        ImageId(u32::try_from(id1).unwrap_or(u32::MAX)),
        ImageId(id2 as u32),
    )
}

/// Two image ids, smaller first.
type ImagePair = (ImageId, ImageId);

/// A COLMAP database opened read-only.
pub struct ColmapDatabase {
    conn: Connection,
    path: PathBuf,
}

impl std::fmt::Debug for ColmapDatabase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ColmapDatabase")
            .field("path", &self.path)
            .finish()
    }
}

fn f64s(blob: &[u8]) -> Option<Vec<f64>> {
    (blob.len() % 8 == 0).then(|| {
        blob.chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect()
    })
}

fn u32_pairs(blob: &[u8]) -> Vec<[u32; 2]> {
    blob.chunks_exact(8)
        .map(|c| {
            [
                u32::from_le_bytes([c[0], c[1], c[2], c[3]]),
                u32::from_le_bytes([c[4], c[5], c[6], c[7]]),
            ]
        })
        .collect()
}

/// Checks the SQLite magic and, where the header's page count is valid, that the file holds all
/// its pages: SQLite itself reads missing pages as zeros and may only fail on some queries.
fn check_sqlite_header(path: &Path) -> Result<(), DbErrorKind> {
    use std::io::Read;
    let mut file = std::fs::File::open(path)?;
    let actual = file.metadata()?.len();
    let mut header = [0u8; 100];
    if actual < 100 {
        return Err(DbErrorKind::NotSqlite(if actual == 0 {
            "empty file"
        } else {
            "shorter than an SQLite header"
        }));
    }
    file.read_exact(&mut header)?;
    if &header[..16] != b"SQLite format 3\0" {
        return Err(DbErrorKind::NotSqlite("no SQLite magic string"));
    }
    let be32 = |at: usize| {
        u32::from_be_bytes([header[at], header[at + 1], header[at + 2], header[at + 3]])
    };
    let page_size = match u16::from_be_bytes([header[16], header[17]]) {
        1 => 65_536,
        n => u64::from(n),
    };
    let page_count = u64::from(be32(28));
    // The in-header size is valid only when the change counter equals version-valid-for.
    if page_count > 0 && be32(24) == be32(92) {
        let expected = page_count * page_size;
        if actual < expected {
            return Err(DbErrorKind::Truncated { expected, actual });
        }
    }
    Ok(())
}

impl ColmapDatabase {
    /// Opens `path` read-only and checks that it has COLMAP's tables.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, DbError> {
        let path = path.as_ref().to_path_buf();
        let err = |kind| DbError {
            path: path.clone(),
            kind,
        };
        if path.is_dir() {
            return Err(err(DbErrorKind::IsDirectory));
        }
        match std::fs::metadata(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(err(DbErrorKind::NotFound))
            }
            // A symlink loop or a directory that cannot be read: the OS says which.
            Err(e) => return Err(err(e.into())),
            Ok(_) => {}
        }
        crate::io::check_input_file(&path).map_err(|e| err(e.into()))?;
        check_sqlite_header(&path).map_err(err)?;
        let conn = Connection::open_with_flags(
            &path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(|e| err(e.into()))?;
        let db = ColmapDatabase { conn, path };
        for table in TABLES {
            let found: Option<String> = db
                .conn
                .query_row(
                    "SELECT name FROM sqlite_master WHERE type = 'table' AND name = ?1",
                    [table],
                    |row| row.get(0),
                )
                .optional()
                .map_err(|e| db.err(e.into()))?;
            if found.is_none() {
                return Err(db.err(DbErrorKind::MissingTable(table)));
            }
        }
        Ok(db)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn err(&self, kind: DbErrorKind) -> DbError {
        DbError {
            path: self.path.clone(),
            kind,
        }
    }

    /// An SQLite error reading `table` (at the row with key `row`, where known).
    fn sql_in(
        &self,
        table: &'static str,
        row: Option<(&'static str, i64)>,
    ) -> impl Fn(rusqlite::Error) -> DbError + '_ {
        move |source| self.err(DbErrorKind::SqliteIn { table, row, source })
    }

    /// Runs `sql` on `table`, whose first column is the table's integer key `key`, decodes the
    /// other columns of each row with `decode` and hands them to `visit`, one row at a time
    /// (blobs are not all held at once). SQLite's decoding errors name the table and the row.
    fn each_row<T>(
        &self,
        table: &'static str,
        key: &'static str,
        sql: &str,
        decode: impl Fn(&rusqlite::Row<'_>) -> rusqlite::Result<T>,
        mut visit: impl FnMut(i64, T) -> Result<(), DbError>,
    ) -> Result<(), DbError> {
        let mut stmt = self.conn.prepare(sql).map_err(self.sql_in(table, None))?;
        let mut rows = stmt.query([]).map_err(self.sql_in(table, None))?;
        while let Some(row) = rows.next().map_err(self.sql_in(table, None))? {
            let id: i64 = row.get(0).map_err(self.sql_in(table, None))?;
            let value = decode(row).map_err(self.sql_in(table, Some((key, id))))?;
            visit(id, value)?;
        }
        Ok(())
    }

    fn bad(&self, table: &'static str, key: &'static str, id: i64, what: String) -> DbError {
        self.err(DbErrorKind::BadRow {
            table,
            key,
            id,
            what,
        })
    }

    fn id_u32(&self, table: &'static str, key: &'static str, id: i64) -> Result<u32, DbError> {
        u32::try_from(id).map_err(|_| self.bad(table, key, id, "id out of range".into()))
    }

    pub fn cameras(&self) -> Result<BTreeMap<CameraId, DbCamera>, DbError> {
        let mut cameras = BTreeMap::new();
        self.each_row(
            "cameras",
            "camera_id",
            "SELECT camera_id, model, width, height, params, prior_focal_length FROM cameras",
            |row| {
                Ok((
                    row.get::<_, i64>(1)?,
                    row.get::<_, i64>(2)?,
                    row.get::<_, i64>(3)?,
                    row.get::<_, Option<Vec<u8>>>(4)?,
                    row.get::<_, i64>(5)?,
                ))
            },
            |id, (model, width, height, params, prior)| {
                let bad = |what: String| self.bad("cameras", "camera_id", id, what);
                let model = CameraModel::from_id(model).map_err(|e| bad(e.to_string()))?;
                let params = f64s(&params.unwrap_or_default())
                    .ok_or_else(|| bad("params blob is not a whole number of f64".into()))?;
                let (width, height) = match (u64::try_from(width), u64::try_from(height)) {
                    (Ok(w), Ok(h)) => (w, h),
                    _ => return Err(bad(format!("negative size {width}x{height}"))),
                };
                let camera_id = CameraId(self.id_u32("cameras", "camera_id", id)?);
                let camera = Camera::new(camera_id, model, width, height, params)
                    .map_err(|e: CameraError| bad(e.to_string()))?;
                // A 0×0 or NaN-focal camera would pass through SfM into the output model (and
                // divide by zero on the way): refuse it here, naming the camera.
                camera.check().map_err(|e| bad(e.to_string()))?;
                cameras.insert(
                    camera_id,
                    DbCamera {
                        camera,
                        prior_focal_length: prior != 0,
                    },
                );
                Ok(())
            },
        )?;
        Ok(cameras)
    }

    pub fn images(&self) -> Result<BTreeMap<ImageId, DbImage>, DbError> {
        let mut images = BTreeMap::new();
        self.each_row(
            "images",
            "image_id",
            "SELECT image_id, name, camera_id, prior_qw, prior_qx, prior_qy, prior_qz, \
             prior_tx, prior_ty, prior_tz FROM images",
            |row| {
                Ok((
                    row.get::<_, String>(1)?,
                    row.get::<_, i64>(2)?,
                    [row.get(3)?, row.get(4)?, row.get(5)?, row.get(6)?],
                    [row.get(7)?, row.get(8)?, row.get(9)?],
                ))
            },
            |id, (name, camera_id, prior_q, prior_t)| {
                let image_id = ImageId(self.id_u32("images", "image_id", id)?);
                let camera_id = CameraId(u32::try_from(camera_id).map_err(|_| {
                    self.bad(
                        "images",
                        "image_id",
                        id,
                        format!("camera_id {camera_id} out of range"),
                    )
                })?);
                // An empty name has no file and writes a text model no reader can split; a
                // line break would end the text model's image line.
                if name.is_empty() || name.contains(['\n', '\r', '\0']) {
                    return Err(self.bad(
                        "images",
                        "image_id",
                        id,
                        format!("name {name:?} is empty or holds a line break or NUL"),
                    ));
                }
                images.insert(
                    image_id,
                    DbImage {
                        id: image_id,
                        name,
                        camera_id,
                        prior_q,
                        prior_t,
                    },
                );
                Ok(())
            },
        )?;
        Ok(images)
    }

    fn keypoints_from_row(
        &self,
        id: i64,
        rows: i64,
        cols: i64,
        data: Option<Vec<u8>>,
    ) -> Result<Keypoints, DbError> {
        let bad = |what: String| self.bad("keypoints", "image_id", id, what);
        let cols = match cols {
            2 | 4 | 6 => cols as usize,
            // An empty row may carry any cols; COLMAP writes the feature type's width.
            _ if rows == 0 => 2,
            _ => return Err(bad(format!("cols is {cols}, expected 2, 4 or 6"))),
        };
        let data = data.unwrap_or_default();
        let expected = usize::try_from(rows)
            .ok()
            .and_then(|r| r.checked_mul(cols * 4));
        if expected != Some(data.len()) {
            return Err(bad(format!(
                "data has {} bytes, expected {rows}x{cols} f32",
                data.len()
            )));
        }
        let data = data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        Ok(Keypoints { cols, data })
    }

    /// Keypoints of one image, `None` if the image has no keypoints row.
    pub fn keypoints(&self, image_id: ImageId) -> Result<Option<Keypoints>, DbError> {
        let row = self
            .conn
            .query_row(
                "SELECT rows, cols, data FROM keypoints WHERE image_id = ?1",
                [image_id.0],
                |row| Ok((row.get(0)?, row.get(1)?, row.get(2)?)),
            )
            .optional()
            .map_err(self.sql_in("keypoints", Some(("image_id", image_id.0.into()))))?;
        row.map(|(rows, cols, data)| {
            self.keypoints_from_row(i64::from(image_id.0), rows, cols, data)
        })
        .transpose()
    }

    pub fn all_keypoints(&self) -> Result<BTreeMap<ImageId, Keypoints>, DbError> {
        let mut all = BTreeMap::new();
        self.each_row(
            "keypoints",
            "image_id",
            "SELECT image_id, rows, cols, data FROM keypoints",
            |row| Ok((row.get(1)?, row.get(2)?, row.get(3)?)),
            |id, (rows, cols, data)| {
                let image_id = ImageId(self.id_u32("keypoints", "image_id", id)?);
                all.insert(image_id, self.keypoints_from_row(id, rows, cols, data)?);
                Ok(())
            },
        )?;
        Ok(all)
    }

    /// Descriptors of one image, `None` if the image has no descriptors row.
    pub fn descriptors(&self, image_id: ImageId) -> Result<Option<Descriptors>, DbError> {
        let row: Option<(i64, i64, Option<Vec<u8>>)> = self
            .conn
            .query_row(
                "SELECT rows, cols, data FROM descriptors WHERE image_id = ?1",
                [image_id.0],
                |row| Ok((row.get(0)?, row.get(1)?, row.get(2)?)),
            )
            .optional()
            .map_err(self.sql_in("descriptors", Some(("image_id", image_id.0.into()))))?;
        let Some((rows, cols, data)) = row else {
            return Ok(None);
        };
        let id = i64::from(image_id.0);
        if !(1..=1024).contains(&cols) && rows > 0 {
            return Err(self.bad(
                "descriptors",
                "image_id",
                id,
                format!("cols is {cols}, expected 1 to 1024 (SIFT: {DESCRIPTOR_DIM})"),
            ));
        }
        let cols = cols.max(1);
        let data = data.unwrap_or_default();
        if rows < 0 || data.len() as u64 != rows as u64 * cols as u64 {
            return Err(self.bad(
                "descriptors",
                "image_id",
                id,
                format!("data has {} bytes, expected {rows}x{cols}", data.len()),
            ));
        }
        Ok(Some(Descriptors {
            cols: cols as usize,
            data,
        }))
    }

    fn pair_rows(
        &self,
        table: &'static str,
        rows: i64,
        cols: i64,
        pair: i64,
        data: Option<Vec<u8>>,
    ) -> Result<(ImagePair, Vec<[u32; 2]>), DbError> {
        let bad = |what: String| self.bad(table, "pair_id", pair, what);
        let pair_u = u64::try_from(pair).map_err(|_| bad("negative pair_id".into()))?;
        let ids = image_ids_from_pair_id(pair_u);
        if ids.0 .0 == u32::MAX {
            return Err(bad("pair_id out of range".into()));
        }
        // COLMAP never matches an image with itself; such a row is damage, not data.
        if ids.0 == ids.1 {
            return Err(bad(format!("pairs image {} with itself", ids.0)));
        }
        let data = data.unwrap_or_default();
        if rows > 0 && cols != 2 {
            return Err(bad(format!("cols is {cols}, expected 2")));
        }
        if rows < 0 || data.len() as u64 != rows as u64 * 8 {
            return Err(bad(format!(
                "data has {} bytes, expected {rows}x2 u32",
                data.len()
            )));
        }
        Ok((ids, u32_pairs(&data)))
    }

    /// All rows of `matches` (empty ones included), by pair.
    pub fn matches(&self) -> Result<Vec<PairMatches>, DbError> {
        let mut all = Vec::new();
        self.each_row(
            "matches",
            "pair_id",
            "SELECT pair_id, rows, cols, data FROM matches ORDER BY pair_id",
            |row| Ok((row.get(1)?, row.get(2)?, row.get(3)?)),
            |pair, (rows, cols, data)| {
                let ((image_id1, image_id2), matches) =
                    self.pair_rows("matches", rows, cols, pair, data)?;
                all.push(PairMatches {
                    image_id1,
                    image_id2,
                    matches,
                });
                Ok(())
            },
        )?;
        Ok(all)
    }

    /// All rows of `two_view_geometries`, by pair.
    pub fn two_view_geometries(&self) -> Result<Vec<TwoViewGeometry>, DbError> {
        type Row = (i64, i64, Option<Vec<u8>>, i64, [Option<Vec<u8>>; 5]);
        let mut all = Vec::new();
        self.each_row(
            "two_view_geometries",
            "pair_id",
            "SELECT pair_id, rows, cols, data, config, F, E, H, qvec, tvec \
             FROM two_view_geometries ORDER BY pair_id",
            |row| -> rusqlite::Result<Row> {
                Ok((
                    row.get(1)?,
                    row.get(2)?,
                    row.get(3)?,
                    row.get(4)?,
                    [
                        row.get(5)?,
                        row.get(6)?,
                        row.get(7)?,
                        row.get(8)?,
                        row.get(9)?,
                    ],
                ))
            },
            |pair, (rows, cols, data, config, [f, e, h, q, t])| {
                let ((image_id1, image_id2), inlier_matches) =
                    self.pair_rows("two_view_geometries", rows, cols, pair, data)?;
                let bad = |what: String| self.bad("two_view_geometries", "pair_id", pair, what);
                let config = TwoViewConfig::from_id(config)
                    .ok_or_else(|| bad(format!("unknown config {config} (known: 0..=8)")))?;
                let fixed = |blob: Option<Vec<u8>>, n: usize, name: &str| -> Result<_, DbError> {
                    match blob {
                        None => Ok(None),
                        Some(b) if b.is_empty() => Ok(None),
                        Some(b) if b.len() == n * 8 => Ok(f64s(&b)),
                        Some(b) => Err(bad(format!(
                            "{name} has {} bytes, expected {n} f64",
                            b.len()
                        ))),
                    }
                };
                let matrix = |blob, name| -> Result<Option<Matrix3<f64>>, DbError> {
                    Ok(fixed(blob, 9, name)?.map(|v| Matrix3::from_row_slice(&v)))
                };
                all.push(TwoViewGeometry {
                    image_id1,
                    image_id2,
                    config,
                    inlier_matches,
                    f: matrix(f, "F")?,
                    e: matrix(e, "E")?,
                    h: matrix(h, "H")?,
                    qvec: fixed(q, 4, "qvec")?.map(|v| [v[0], v[1], v[2], v[3]]),
                    tvec: fixed(t, 3, "tvec")?.map(|v| Vector3::new(v[0], v[1], v[2])),
                });
                Ok(())
            },
        )?;
        Ok(all)
    }

    /// Keypoints per image (the `rows` column), without decoding blobs.
    pub fn keypoint_counts(&self) -> Result<BTreeMap<ImageId, usize>, DbError> {
        let mut counts = BTreeMap::new();
        self.each_row(
            "keypoints",
            "image_id",
            "SELECT image_id, rows FROM keypoints",
            |row| row.get::<_, i64>(1),
            |id, n| {
                let image_id = ImageId(self.id_u32("keypoints", "image_id", id)?);
                let n = usize::try_from(n)
                    .map_err(|_| self.bad("keypoints", "image_id", id, format!("rows is {n}")))?;
                counts.insert(image_id, n);
                Ok(())
            },
        )?;
        Ok(counts)
    }

    /// Checks that every match and inlier match indexes existing keypoints of both images, so
    /// callers may index keypoints with them without bounds checks failing.
    pub fn check_match_indices(&self) -> Result<(), DbError> {
        let counts = self.keypoint_counts()?;
        let check = |table: &'static str, a: ImageId, b: ImageId, matches: &[[u32; 2]]| {
            let n = |id: ImageId| counts.get(&id).copied().unwrap_or(0);
            let (na, nb) = (n(a), n(b));
            match matches.iter().find(|m| m[0] as usize >= na || m[1] as usize >= nb) {
                None => Ok(()),
                Some(m) => Err(self.bad(
                    table,
                    "pair_id",
                    pair_id(a, b) as i64,
                    format!(
                        "match ({}, {}) is out of range: image {a} has {na} keypoints, image {b} has {nb}",
                        m[0], m[1]
                    ),
                )),
            }
        };
        for m in self.matches()? {
            check("matches", m.image_id1, m.image_id2, &m.matches)?;
        }
        for g in self.two_view_geometries()? {
            check(
                "two_view_geometries",
                g.image_id1,
                g.image_id2,
                &g.inlier_matches,
            )?;
        }
        Ok(())
    }

    fn count(&self, table: &'static str, sql: &str) -> Result<u64, DbError> {
        let n: Option<i64> = self
            .conn
            .query_row(sql, [], |row| row.get(0))
            .map_err(self.sql_in(table, None))?;
        Ok(n.unwrap_or(0).max(0) as u64)
    }

    /// Row and element counts, without decoding blobs.
    pub fn counts(&self) -> Result<DbCounts, DbError> {
        let mut two_view_geometries: BTreeMap<String, u64> = TwoViewConfig::ALL
            .iter()
            .map(|c| (c.name().to_string(), 0))
            .collect();
        let table = "two_view_geometries";
        let mut stmt = self
            .conn
            .prepare("SELECT config, COUNT(*) FROM two_view_geometries GROUP BY config")
            .map_err(self.sql_in(table, None))?;
        let rows = stmt
            .query_map([], |row| Ok((row.get::<_, i64>(0)?, row.get::<_, i64>(1)?)))
            .map_err(self.sql_in(table, None))?;
        for row in rows {
            let (config, n) = row.map_err(self.sql_in(table, None))?;
            let name = TwoViewConfig::from_id(config)
                .map(|c| c.name())
                .ok_or_else(|| {
                    self.err(DbErrorKind::BadRow {
                        table: "two_view_geometries",
                        key: "config",
                        id: config,
                        what: format!("unknown config {config} (known: 0..=8) in {n} rows"),
                    })
                })?;
            *two_view_geometries.entry(name.to_string()).or_insert(0) += n.max(0) as u64;
        }
        Ok(DbCounts {
            cameras: self.count("cameras", "SELECT COUNT(*) FROM cameras")?,
            images: self.count("images", "SELECT COUNT(*) FROM images")?,
            keypoints: self.count("keypoints", "SELECT SUM(rows) FROM keypoints")?,
            matched_pairs: self.count("matches", "SELECT COUNT(*) FROM matches WHERE rows > 0")?,
            matches: self.count("matches", "SELECT SUM(rows) FROM matches")?,
            two_view_geometries,
            inlier_matches: self.count(
                "two_view_geometries",
                "SELECT SUM(rows) FROM two_view_geometries",
            )?,
        })
    }
}

#[cfg(test)]
mod tests;
