//! Writing a COLMAP 3.8 `database.db` (path F writes its own features and matches; tests write
//! synthetic scenes): COLMAP's schema, then rows, into a temp file renamed on `finish`.

use std::path::{Path, PathBuf};

use rusqlite::{params, Connection};

use super::*;

/// COLMAP 3.8's schema, statement for statement as its `database_creator` leaves it in
/// `sqlite_master` (so a schema comparison against a COLMAP-made database is exact).
const SCHEMA: [&str; 7] = [
    "CREATE TABLE IF NOT EXISTS cameras   (camera_id            INTEGER  PRIMARY KEY AUTOINCREMENT  NOT NULL,    model                INTEGER                             NOT NULL,    width                INTEGER                             NOT NULL,    height               INTEGER                             NOT NULL,    params               BLOB,    prior_focal_length   INTEGER                             NOT NULL);",
    "CREATE TABLE IF NOT EXISTS images   (image_id   INTEGER  PRIMARY KEY AUTOINCREMENT  NOT NULL,    name       TEXT                                NOT NULL UNIQUE,    camera_id  INTEGER                             NOT NULL,    prior_qw   REAL,    prior_qx   REAL,    prior_qy   REAL,    prior_qz   REAL,    prior_tx   REAL,    prior_ty   REAL,    prior_tz   REAL,CONSTRAINT image_id_check CHECK(image_id >= 0 and image_id < 2147483647),FOREIGN KEY(camera_id) REFERENCES cameras(camera_id));",
    "CREATE UNIQUE INDEX IF NOT EXISTS index_name ON images(name);",
    "CREATE TABLE IF NOT EXISTS keypoints   (image_id  INTEGER  PRIMARY KEY  NOT NULL,    rows      INTEGER               NOT NULL,    cols      INTEGER               NOT NULL,    data      BLOB,FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);",
    "CREATE TABLE IF NOT EXISTS descriptors   (image_id  INTEGER  PRIMARY KEY  NOT NULL,    rows      INTEGER               NOT NULL,    cols      INTEGER               NOT NULL,    data      BLOB,FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);",
    "CREATE TABLE IF NOT EXISTS matches   (pair_id  INTEGER  PRIMARY KEY  NOT NULL,    rows     INTEGER               NOT NULL,    cols     INTEGER               NOT NULL,    data     BLOB);",
    "CREATE TABLE IF NOT EXISTS two_view_geometries   (pair_id  INTEGER  PRIMARY KEY  NOT NULL,    rows     INTEGER               NOT NULL,    cols     INTEGER               NOT NULL,    data     BLOB,    config   INTEGER               NOT NULL,    F        BLOB,    E        BLOB,    H        BLOB,    qvec     BLOB,    tvec     BLOB);",
];

fn f64_bytes(values: &[f64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn u32_pair_bytes(pairs: &[[u32; 2]]) -> Vec<u8> {
    pairs
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect()
}

fn matrix_blob(m: &Option<Matrix3<f64>>) -> Option<Vec<u8>> {
    // Row-major on disk; nalgebra is column-major, so write the transpose's storage.
    m.map(|m| f64_bytes(m.transpose().as_slice()))
}

/// Writes a new COLMAP 3.8 database. Rows go into one transaction in a temp file next to the
/// target; [`DatabaseWriter::finish`] commits and renames it into place.
pub struct DatabaseWriter {
    conn: Connection,
    tmp: PathBuf,
    path: PathBuf,
    /// Removes the temp file (and its journal) unless `finish` renamed it: a writer dropped on an
    /// error or a full disk leaves nothing behind.
    guard: TempGuard,
}

struct TempGuard {
    tmp: PathBuf,
    armed: bool,
    /// Ctrl-C removes the temp file too ([`crate::io::interrupt`]).
    _tracked: crate::io::interrupt::Tracked,
}

impl Drop for TempGuard {
    fn drop(&mut self) {
        if self.armed {
            let _ = std::fs::remove_file(&self.tmp);
            let mut journal = self.tmp.clone().into_os_string();
            journal.push("-journal");
            let _ = std::fs::remove_file(journal);
        }
    }
}

impl std::fmt::Debug for DatabaseWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DatabaseWriter")
            .field("path", &self.path)
            .finish()
    }
}

impl DatabaseWriter {
    /// Starts a database at `path`, which must not exist yet.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, DbError> {
        let path = path.as_ref().to_path_buf();
        let err = |kind| DbError {
            path: path.clone(),
            kind,
        };
        if path.exists() {
            return Err(err(DbErrorKind::Exists));
        }
        let tmp = crate::io::temp_sibling(&path);
        let _ = std::fs::remove_file(&tmp);
        // An empty file is a valid new SQLite database; creating it first turns an unwritable
        // folder into the OS's own words instead of SQLite's "unable to open database file".
        std::fs::File::create(&tmp).map_err(|e| err(e.into()))?;
        let conn = Connection::open(&tmp).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            err(e.into())
        })?;
        let setup = || -> rusqlite::Result<()> {
            for statement in SCHEMA {
                conn.execute_batch(statement)?;
            }
            conn.pragma_update(None, "user_version", COLMAP_USER_VERSION)?;
            conn.execute_batch("BEGIN")
        };
        let guard = TempGuard {
            tmp: tmp.clone(),
            armed: true,
            _tracked: crate::io::interrupt::track(&tmp),
        };
        setup().map_err(|e| err(e.into()))?;
        Ok(DatabaseWriter {
            conn,
            tmp,
            path,
            guard,
        })
    }

    fn err(&self, e: rusqlite::Error) -> DbError {
        DbError {
            path: self.path.clone(),
            kind: e.into(),
        }
    }

    pub fn add_camera(&mut self, camera: &DbCamera) -> Result<(), DbError> {
        let c = &camera.camera;
        self.conn
            .execute(
                "INSERT INTO cameras (camera_id, model, width, height, params, prior_focal_length) \
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                params![
                    c.id.0,
                    c.model.id(),
                    c.width as i64,
                    c.height as i64,
                    f64_bytes(&c.params),
                    i64::from(camera.prior_focal_length)
                ],
            )
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    pub fn add_image(&mut self, image: &DbImage) -> Result<(), DbError> {
        let [qw, qx, qy, qz] = image.prior_q;
        let [tx, ty, tz] = image.prior_t;
        self.conn
            .execute(
                "INSERT INTO images (image_id, name, camera_id, prior_qw, prior_qx, prior_qy, \
                 prior_qz, prior_tx, prior_ty, prior_tz) \
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)",
                params![
                    image.id.0,
                    image.name,
                    image.camera_id.0,
                    qw,
                    qx,
                    qy,
                    qz,
                    tx,
                    ty,
                    tz
                ],
            )
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    pub fn add_keypoints(
        &mut self,
        image_id: ImageId,
        keypoints: &Keypoints,
    ) -> Result<(), DbError> {
        let data: Vec<u8> = keypoints
            .data
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        self.conn
            .execute(
                "INSERT INTO keypoints (image_id, rows, cols, data) VALUES (?1, ?2, ?3, ?4)",
                params![
                    image_id.0,
                    keypoints.len() as i64,
                    keypoints.cols as i64,
                    data
                ],
            )
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    pub fn add_descriptors(
        &mut self,
        image_id: ImageId,
        descriptors: &Descriptors,
    ) -> Result<(), DbError> {
        self.conn
            .execute(
                "INSERT INTO descriptors (image_id, rows, cols, data) VALUES (?1, ?2, ?3, ?4)",
                params![
                    image_id.0,
                    descriptors.len() as i64,
                    descriptors.cols as i64,
                    descriptors.data
                ],
            )
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// Matches between images `a` and `b` as (index in a, index in b); stored with the smaller
    /// id first (columns swapped when a > b).
    pub fn add_matches(
        &mut self,
        a: ImageId,
        b: ImageId,
        matches: &[[u32; 2]],
    ) -> Result<(), DbError> {
        let swapped: Vec<[u32; 2]>;
        let matches = if a.0 > b.0 {
            swapped = matches.iter().map(|m| [m[1], m[0]]).collect();
            &swapped
        } else {
            matches
        };
        self.conn
            .execute(
                "INSERT INTO matches (pair_id, rows, cols, data) VALUES (?1, ?2, 2, ?3)",
                params![
                    pair_id(a, b) as i64,
                    matches.len() as i64,
                    u32_pair_bytes(matches)
                ],
            )
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// A two-view geometry as given (image_id1 < image_id2 expected, as COLMAP stores them).
    pub fn add_two_view_geometry(&mut self, geometry: &TwoViewGeometry) -> Result<(), DbError> {
        let g = geometry;
        let qvec = g.qvec.map(|q| f64_bytes(&q));
        let tvec = g.tvec.map(|t| f64_bytes(t.as_slice()));
        self.conn
            .execute(
                "INSERT INTO two_view_geometries (pair_id, rows, cols, data, config, F, E, H, \
                 qvec, tvec) VALUES (?1, ?2, 2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
                params![
                    pair_id(g.image_id1, g.image_id2) as i64,
                    g.inlier_matches.len() as i64,
                    u32_pair_bytes(&g.inlier_matches),
                    g.config as i64,
                    matrix_blob(&g.f),
                    matrix_blob(&g.e),
                    matrix_blob(&g.h),
                    qvec,
                    tvec
                ],
            )
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// Commits, closes and renames the database into place.
    pub fn finish(self) -> Result<(), DbError> {
        let DatabaseWriter {
            conn,
            tmp,
            path,
            mut guard,
        } = self;
        let err = |kind| DbError {
            path: path.clone(),
            kind,
        };
        conn.execute_batch("COMMIT").map_err(|e| err(e.into()))?;
        // Rollback-journal mode, not COLMAP's WAL: read-only readers of a WAL database leave
        // `-shm`/`-wal` files behind, and COLMAP switches a database to WAL itself on open.
        conn.close().map_err(|(_, e)| err(e.into()))?;
        std::fs::rename(&tmp, &path).map_err(|e| err(e.into()))?;
        guard.armed = false;
        Ok(())
    }
}
