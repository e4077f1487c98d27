//! The fuzz targets: seeds from fixtures (or built here from them) and the library call each
//! input goes through. Parsers that read paths get the input in a temp file.

use std::path::{Path, PathBuf};

use glomesh::io::colmap_db::ColmapDatabase;
use glomesh::io::colmap_model::{parse_model, ModelFormat};
use glomesh::train::checkpoint::{Checkpoint, RngState, VecAdamState};

use super::Target;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn lund() -> PathBuf {
    root().join("fixtures/lund-mini")
}

/// A file the target's inputs are written to before a path-based reader reads them (the temp
/// directory lives as long as the target's closure).
fn temp_file(name: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    (dir, path)
}

fn database() -> Target {
    // lund-mini cut to its first three images keeps the seed small (a few hundred KB).
    let (dir, seed_path) = temp_file("seed.db");
    std::fs::copy(lund().join("database.db"), &seed_path).unwrap();
    let conn = rusqlite::Connection::open(&seed_path).unwrap();
    conn.execute_batch(
        "DELETE FROM images WHERE image_id > 3; DELETE FROM keypoints WHERE image_id > 3;
         DELETE FROM descriptors; DELETE FROM matches WHERE pair_id > 3 * 2147483647 + 3;
         DELETE FROM two_view_geometries WHERE pair_id > 3 * 2147483647 + 3; VACUUM;",
    )
    .unwrap();
    drop(conn);
    let seeds = vec![std::fs::read(&seed_path).unwrap()];
    let path = dir.path().join("input.db");
    Target {
        name: "database",
        seeds,
        parse: Box::new(move |bytes| {
            let _keep = &dir;
            std::fs::write(&path, bytes).unwrap();
            if let Ok(db) = ColmapDatabase::open(&path) {
                let _ = db.cameras();
                let _ = db.images();
                let _ = db.all_keypoints();
                let _ = db.matches();
                let _ = db.two_view_geometries();
                let _ = db.check_match_indices();
                let _ = db.counts();
                let _ = glomesh::sfm::view_graph::load_view_graph(&db);
            }
        }),
    }
}

/// The input replaces each of the model's three files in turn (the others as in the seed).
fn model(name: &'static str, dir: &Path, format: ModelFormat) -> Target {
    let ext = format.extension();
    let files: Vec<Vec<u8>> = ["cameras", "images", "points3D"]
        .iter()
        .map(|f| std::fs::read(dir.join(format!("{f}.{ext}"))).unwrap())
        .collect();
    let seeds = files.clone();
    Target {
        name,
        seeds,
        parse: Box::new(move |bytes| {
            for slot in 0..3 {
                let mut parts = [&files[0][..], &files[1][..], &files[2][..]];
                parts[slot] = bytes;
                let _ = parse_model(format, parts);
            }
        }),
    }
}

fn splat_ply() -> Target {
    let model = glomesh::io::colmap_model::read_model(lund().join("sparse/0")).unwrap();
    let g = glomesh::train::run::initial_gaussians(&model, &Default::default()).unwrap();
    let full = glomesh::splat::ply::encode_ply(&g).unwrap();
    Target {
        name: "splat-ply",
        seeds: vec![full],
        parse: Box::new(|bytes| {
            let _ = glomesh::splat::ply::parse_ply(bytes);
        }),
    }
}

/// A 6×6 grid of quads as triangles: small, with every element kind a reader handles.
fn grid() -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let n = 6u32;
    let positions = (0..n * n)
        .map(|k| [f64::from(k % n), f64::from(k / n), 0.1 * f64::from(k % 3)])
        .collect();
    let mut faces = Vec::new();
    for y in 0..n - 1 {
        for x in 0..n - 1 {
            let a = y * n + x;
            faces.push([a, a + 1, a + n + 1]);
            faces.push([a, a + n + 1, a + n]);
        }
    }
    (positions, faces)
}

fn mesh_seeds(ext: &str) -> Vec<Vec<u8>> {
    let (p, f) = grid();
    let vertices: String = p
        .iter()
        .map(|v| format!("{} {} {}\n", v[0], v[1], v[2]))
        .collect();
    match ext {
        "obj" => {
            let mut s: String = p
                .iter()
                .map(|v| format!("v {} {} {}\n", v[0], v[1], v[2]))
                .collect();
            s += "vn 0 0 1\nvt 0.5 0.5\n";
            for t in &f {
                s += &format!("f {}/1/1 {}//1 {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
            }
            s += "f -1 -2 -3 -4\n";
            vec![s.into_bytes()]
        }
        "off" => {
            let mut s = format!("OFF\n{} {} 0\n{vertices}", p.len(), f.len());
            for t in &f {
                s += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
            }
            vec![s.into_bytes()]
        }
        "ply" => {
            let header = |format: &str| {
                format!(
                    "ply\nformat {format} 1.0\nelement vertex {}\nproperty float x\n\
                     property float y\nproperty float z\nelement face {}\n\
                     property list uchar int vertex_indices\nend_header\n",
                    p.len(),
                    f.len()
                )
            };
            let mut ascii = header("ascii") + &vertices;
            for t in &f {
                ascii += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
            }
            let mut binary = header("binary_little_endian").into_bytes();
            for v in &p {
                for c in v {
                    binary.extend((*c as f32).to_le_bytes());
                }
            }
            for t in &f {
                binary.push(3);
                for i in t {
                    binary.extend((*i as i32).to_le_bytes());
                }
            }
            vec![ascii.into_bytes(), binary]
        }
        _ => {
            let mesh = glomesh::mesh::TriMesh::new(p, f);
            let (_dir, path) = temp_file("seed.glb");
            glomesh::mesh::write_glb(&path, &mesh).unwrap();
            vec![std::fs::read(&path).unwrap()]
        }
    }
}

fn mesh(name: &'static str, ext: &'static str) -> Target {
    let (dir, path) = temp_file(&format!("input.{ext}"));
    Target {
        name,
        seeds: mesh_seeds(ext),
        parse: Box::new(move |bytes| {
            let _keep = &dir;
            std::fs::write(&path, bytes).unwrap();
            let _ = glomesh::mesh::read_mesh(&path);
        }),
    }
}

fn checkpoint() -> Target {
    use glomesh::train::checkpoint::GroupState;
    use glomesh::train::params::GAUSSIAN_GROUPS;
    let n = 3;
    let groups = GAUSSIAN_GROUPS
        .iter()
        .map(|g| GroupState {
            name: g.name.to_string(),
            stride: g.stride,
            values: vec![0.25; g.stride * n],
            m: vec![0.01; g.stride * n],
            v: vec![0.001; g.stride * n],
        })
        .collect();
    let c = Checkpoint {
        step: 7,
        options: serde_json::json!({"train": {"steps": 7}}),
        sh_degree: 1,
        groups,
        groups_adam_step: 7,
        image_ids: vec![glomesh::ids::ImageId(1), glomesh::ids::ImageId(4)],
        cam_from_world: vec![nalgebra::Isometry3::identity(); 2],
        pose_adam: VecAdamState {
            step: 3,
            m: vec![[0.1; 6]; 2],
            v: vec![[0.2; 6]; 2],
        },
        pose_frozen: vec![true, false],
        point_ids: vec![glomesh::ids::Point3DId(5), glomesh::ids::Point3DId(9)],
        points_world: vec![nalgebra::Vector3::new(1.0, 2.0, 3.0); 2],
        point_adam: VecAdamState {
            step: 3,
            m: vec![[0.3; 3]; 2],
            v: vec![[0.4; 3]; 2],
        },
        rng: RngState {
            seed: [7; 32],
            stream: 2,
            word_pos: 12345,
        },
    };
    Target {
        name: "checkpoint",
        seeds: vec![c.to_bytes().unwrap()],
        parse: Box::new(|bytes| {
            let _ = Checkpoint::from_bytes(bytes);
        }),
    }
}

fn image() -> Target {
    let photo = image::open(lund().join("images/01.jpg")).unwrap();
    let small = photo.resize_exact(48, 36, image::imageops::FilterType::Triangle);
    let encode = |format| {
        let mut out = std::io::Cursor::new(Vec::new());
        small.write_to(&mut out, format).unwrap();
        out.into_inner()
    };
    let seeds = vec![
        encode(image::ImageFormat::Jpeg),
        encode(image::ImageFormat::Png),
    ];
    let (dir, path) = temp_file("input.jpg");
    Target {
        name: "image",
        seeds,
        parse: Box::new(move |bytes| {
            let _keep = &dir;
            std::fs::write(&path, bytes).unwrap();
            let _ = glomesh::io::images::image_size(&path);
            let _ = glomesh::io::images::read_rgba_f32(&path);
        }),
    }
}

pub fn all() -> Vec<Target> {
    vec![
        database(),
        model("model-bin", &lund().join("sparse/0"), ModelFormat::Binary),
        model("model-txt", &lund().join("sparse_txt"), ModelFormat::Text),
        splat_ply(),
        mesh("mesh-obj", "obj"),
        mesh("mesh-ply", "ply"),
        mesh("mesh-off", "off"),
        mesh("mesh-glb", "glb"),
        checkpoint(),
        image(),
    ]
}
