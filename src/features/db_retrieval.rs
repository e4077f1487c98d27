//! Retrieval pairs for a database whose features another program made (path A: COLMAP's SIFT):
//! VLAD ([`super::pairs::Codebook`]) of the descriptors stored in the database, read one image
//! at a time so that memory does not grow with the capture, and the pairs as COLMAP's match list
//! (`matches_importer --match_type pairs`). COLMAP's own retrieval (`vocab_tree_matcher`) needs
//! a vocabulary-tree file that Debian does not ship and that would have to be downloaded.

use std::collections::BTreeMap;

use crate::ids::ImageId;
use crate::io::colmap_db::{ColmapDatabase, DbError, Descriptors};

use super::pairs::{normalize, sample_per_image, sample_rows, select_pairs, Codebook, PairOptions};

#[derive(Debug, thiserror::Error)]
pub enum DbRetrievalError {
    #[error(transparent)]
    Db(#[from] DbError),
    #[error("{}: no image named `{name}` (the feature extractor did not add it)", database.display())]
    MissingImage {
        database: std::path::PathBuf,
        name: String,
    },
    #[error("{}: no image has descriptors: nothing to retrieve by", database.display())]
    NoDescriptors { database: std::path::PathBuf },
    #[error(
        "{}: `{name}` has descriptors of {cols} values, `{first}` of {dim}: one feature type per database",
        database.display()
    )]
    MixedWidths {
        database: std::path::PathBuf,
        name: String,
        cols: usize,
        first: String,
        dim: usize,
    },
}

/// Unit f32 rows of stored descriptors. COLMAP 3.8 keeps SIFT L1-root-normalized and scaled by
/// 512 into u8; the scale does not matter here, each row is made unit length again.
pub fn unit_rows(descriptors: &Descriptors) -> Vec<f32> {
    let mut rows: Vec<f32> = descriptors.data.iter().map(|&x| f32::from(x)).collect();
    if descriptors.cols > 0 {
        rows.chunks_mut(descriptors.cols).for_each(normalize);
    }
    rows
}

/// The database's images in the order of `names`.
fn image_ids(db: &ColmapDatabase, names: &[String]) -> Result<Vec<ImageId>, DbRetrievalError> {
    let by_name: BTreeMap<String, ImageId> = db
        .images()?
        .into_values()
        .map(|image| (image.name, image.id))
        .collect();
    names
        .iter()
        .map(|name| {
            by_name
                .get(name)
                .copied()
                .ok_or_else(|| DbRetrievalError::MissingImage {
                    database: db.path().to_path_buf(),
                    name: name.clone(),
                })
        })
        .collect()
}

/// VLAD of each named image's stored descriptors (an image without any: a zero vector, which
/// [`select_pairs`] neither retrieves nor retrieves for). Two passes over the database, one image
/// at a time: a sample for the codebook, then the VLADs.
pub fn database_vlad(
    db: &ColmapDatabase,
    names: &[String],
    options: &PairOptions,
) -> Result<Vec<Vec<f32>>, DbRetrievalError> {
    let ids = image_ids(db, names)?;
    let read = |id: ImageId| -> Result<(Vec<f32>, usize), DbRetrievalError> {
        Ok(match db.descriptors(id)? {
            Some(d) if !d.is_empty() => (unit_rows(&d), d.cols),
            _ => (Vec::new(), 0),
        })
    };
    let per_image = sample_per_image(ids.len(), options.vlad_words);
    let mut sample = Vec::new();
    let mut first: Option<(usize, usize)> = None;
    for (i, &id) in ids.iter().enumerate() {
        let (rows, cols) = read(id)?;
        if cols == 0 {
            continue;
        }
        let (f, dim) = *first.get_or_insert((i, cols));
        if cols != dim {
            return Err(DbRetrievalError::MixedWidths {
                database: db.path().to_path_buf(),
                name: names[i].clone(),
                cols,
                first: names[f].clone(),
                dim,
            });
        }
        sample.extend(sample_rows(&rows, cols, per_image));
    }
    let Some((_, dim)) = first else {
        return Err(DbRetrievalError::NoDescriptors {
            database: db.path().to_path_buf(),
        });
    };
    let codebook = Codebook::learn(&sample, dim, options.vlad_words, options.seed);
    ids.iter()
        .map(|&id| Ok(codebook.vlad(&read(id)?.0)))
        .collect()
}

/// The pairs of `names` by `options` (retrieval: VLAD of the database's descriptors).
pub fn database_pairs(
    db: &ColmapDatabase,
    names: &[String],
    options: &PairOptions,
) -> Result<Vec<(usize, usize)>, DbRetrievalError> {
    select_pairs(names, options, || database_vlad(db, names, options))
}

/// COLMAP's match list: one `NAME1 NAME2` line per pair (names that
/// [`name_fits_match_list`]).
pub fn match_list(names: &[String], pairs: &[(usize, usize)]) -> String {
    pairs
        .iter()
        .map(|&(i, j)| format!("{} {}\n", names[i], names[j]))
        .collect()
}

/// Whether COLMAP can read `name` back from a match list: it splits lines at spaces and skips
/// those that start with `#`.
pub fn name_fits_match_list(name: &str) -> bool {
    !name.contains([' ', '\n', '\r']) && !name.starts_with('#')
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::pairs::PairMode;
    use std::path::Path;

    fn lund() -> ColmapDatabase {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/lund-mini/database.db");
        ColmapDatabase::open(path).unwrap()
    }

    fn names(db: &ColmapDatabase) -> Vec<String> {
        db.images().unwrap().into_values().map(|i| i.name).collect()
    }

    /// COLMAP's verified inliers of each pair of the named images (0 where none).
    fn inliers(db: &ColmapDatabase, names: &[String]) -> Vec<Vec<usize>> {
        let ids = image_ids(db, names).unwrap();
        let index: BTreeMap<ImageId, usize> =
            ids.iter().enumerate().map(|(i, &id)| (id, i)).collect();
        let mut out = vec![vec![0; names.len()]; names.len()];
        for g in db.two_view_geometries().unwrap() {
            let (a, b) = (index[&g.image_id1], index[&g.image_id2]);
            out[a][b] = g.inlier_matches.len();
            out[b][a] = g.inlier_matches.len();
        }
        out
    }

    /// lund-mini's 12 facade photos: by COLMAP's exhaustive matching, each photo's VLAD nearest
    /// is a verified pair with 59–307 inliers, and the 3 nearest are 32 of the 36 pairs with the
    /// most inliers (3 per photo).
    #[test]
    fn sift_vlad_retrieves_the_photos_colmap_verified() {
        let db = lund();
        let names = names(&db);
        let n = names.len();
        let options = PairOptions::default();
        let global = database_vlad(&db, &names, &options).unwrap();
        let inliers = inliers(&db, &names);
        let (mut found, mut nearest_inliers) = (0, Vec::new());
        for i in 0..n {
            let cosine =
                |j: usize| -> f32 { global[i].iter().zip(&global[j]).map(|(a, b)| a * b).sum() };
            let mut by_cosine: Vec<usize> = (0..n).filter(|&j| j != i).collect();
            by_cosine.sort_by(|&a, &b| cosine(b).total_cmp(&cosine(a)));
            let mut by_inliers = by_cosine.clone();
            by_inliers.sort_by_key(|&j| std::cmp::Reverse(inliers[i][j]));
            found += by_inliers[..3]
                .iter()
                .filter(|j| by_cosine[..3].contains(j))
                .count();
            nearest_inliers.push(inliers[i][by_cosine[0]]);
        }
        assert!(
            nearest_inliers.iter().all(|&m| m >= 50),
            "{nearest_inliers:?}"
        );
        assert!(
            found >= 27,
            "{found} of the 36 best-verified pairs retrieved"
        );
    }

    #[test]
    fn retrieval_pairs_are_fewer_than_all_and_listed_for_colmap() {
        let db = lund();
        let names = names(&db);
        let options = PairOptions {
            mode: PairMode::Retrieval,
            k: 2,
            overlap: 1,
            ..Default::default()
        };
        let pairs = database_pairs(&db, &names, &options).unwrap();
        // 12 photos: 12·2 nearest (a pair found from both sides counts once) plus 11 in sequence.
        assert!(
            pairs.len() >= 12 && pairs.len() <= 12 * 2 + 11,
            "{}",
            pairs.len()
        );
        assert!(pairs.iter().all(|&(i, j)| i < j && j < names.len()));
        let list = match_list(&names, &pairs);
        assert_eq!(list.lines().count(), pairs.len());
        assert_eq!(list.lines().next().unwrap().split(' ').count(), 2);
        // Every pair for as many photos as k + 1: the database is not read.
        let everything = PairOptions { k: 11, ..options };
        assert_eq!(database_pairs(&db, &names, &everything).unwrap().len(), 66);
        let missing = database_pairs(
            &db,
            &[
                "nope.jpg".into(),
                names[0].clone(),
                names[1].clone(),
                names[2].clone(),
            ],
            &options,
        );
        assert!(matches!(
            missing,
            Err(DbRetrievalError::MissingImage { .. })
        ));
        assert!(!name_fits_match_list("my photo.jpg") && !name_fits_match_list("#1.jpg"));
        assert!(name_fits_match_list("a.jpg"));
    }

    /// A copy of lund-mini's database with `sql` run on it.
    fn edited(sql: &str) -> (tempfile::TempDir, ColmapDatabase) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("database.db");
        std::fs::copy(lund().path(), &path).unwrap();
        rusqlite::Connection::open(&path)
            .unwrap()
            .execute_batch(sql)
            .unwrap();
        let db = ColmapDatabase::open(&path).unwrap();
        (dir, db)
    }

    #[test]
    fn images_without_descriptors_are_left_to_the_sequence_and_mixed_widths_refused() {
        let options = PairOptions {
            k: 2,
            overlap: 0,
            ..Default::default()
        };
        let (_dir, db) = edited("DELETE FROM descriptors WHERE image_id = 5;");
        let names = names(&db);
        let name = &db.images().unwrap()[&ImageId(5)].name;
        let five = names.iter().position(|n| n == name).unwrap();
        let pairs = database_pairs(&db, &names, &options).unwrap();
        assert!(
            pairs.iter().all(|&(i, j)| i != five && j != five),
            "{pairs:?}"
        );
        let (_dir, db) = edited("DELETE FROM descriptors;");
        let none = database_pairs(&db, &names, &options);
        assert!(matches!(none, Err(DbRetrievalError::NoDescriptors { .. })));
        let (_dir, db) =
            edited("UPDATE descriptors SET cols = 64, rows = rows * 2 WHERE image_id = 12;");
        let mixed = database_pairs(&db, &names, &options);
        assert!(
            matches!(mixed, Err(DbRetrievalError::MixedWidths { .. })),
            "{mixed:?}"
        );
    }
}
