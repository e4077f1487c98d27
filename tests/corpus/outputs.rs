//! Outputs that would overwrite an input: `--output` (or `--out`, `--html`) equal to or inside an
//! input, or an input at a path the command writes; and outputs taken by a user's file (a file
//! where a model directory goes, a file in the directory `render` replaces). Each is refused
//! before anything is written, and the input (or the user's file) keeps its bytes.

use std::path::Path;

use super::harness::{lund, root, Case, Scratch};
use crate::args;

pub fn cases(s: &Scratch) -> Vec<Case> {
    let copy = |name: &str, from: &Path| s.copy_dir(name, from, |_, b| b);
    let images = copy("images", &lund().join("images"));
    let model = copy("model", &lund().join("sparse/0"));
    let pinhole = copy("pinhole", &root().join("fixtures/garden-mini/sparse"));
    let db = s.file(
        "data/database.db",
        std::fs::read(lund().join("database.db")).unwrap(),
    );
    let data = db.parent().unwrap().to_path_buf();
    let mesh = s.file(
        "mesh/fandisk.off",
        std::fs::read(root().join("fixtures/meshes/fandisk.off")).unwrap(),
    );
    let tets = s.file(
        "mesh/cube.tet",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nt 0 1 2 3\n",
    );
    let mesh_dir = mesh.parent().unwrap().to_path_buf();
    // A run directory whose sparse/ is the model given: train would overwrite it.
    let run = s.path("run");
    copy("run/sparse", &lund().join("sparse/0"));
    let run_model = run.join("sparse");
    let splats = {
        let sparse = glomesh::io::colmap_model::read_model(&pinhole).unwrap();
        let g = glomesh::train::run::initial_gaussians(&sparse, &Default::default()).unwrap();
        let path = s.path("splats/x.ply");
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        glomesh::splat::ply::write_ply(&path, &g).unwrap();
        path
    };
    let splats_dir = splats.parent().unwrap().to_path_buf();
    let sfm = |output: &Path| {
        args![
            "sfm",
            "--database",
            db,
            "--images",
            images,
            "--output",
            output
        ]
    };
    let triangulate = |output: &Path, images_dir: &Path| {
        args![
            "triangulate",
            "--database",
            db,
            "--model",
            model,
            "--images",
            images_dir,
            "--output",
            output
        ]
    };
    let render = |out: &Path| args!["render", "--model", pinhole, "--splats", splats, "--out", out];
    let train = |model: &Path, output: &Path| super::train_images_args(model, &images, output);
    // A user's file where `--text` puts its model, and in the directory `render` replaces.
    let sfm_taken = s.file("sfm-taken/0-txt", "mine");
    let sfm_taken = sfm_taken.parent().unwrap().to_path_buf();
    let tri_taken = s.file("tri-taken/tri-txt", "mine");
    let tri_taken = tri_taken.parent().unwrap().to_path_buf();
    let renders = s.file("renders/notes.txt", "mine");
    let renders = renders.parent().unwrap().to_path_buf();
    let render_file = s.file("render-file/out", "mine");
    let render_file_dir = render_file.parent().unwrap().to_path_buf();
    // Two images whose PNGs would take one name.
    let clash = copy("clash", &root().join("fixtures/garden-mini/sparse"));
    let images_txt = std::fs::read_to_string(clash.join("images.txt")).unwrap();
    let images_txt = images_txt.replace(" garden_02.png", " garden_00.jpg");
    std::fs::write(clash.join("images.txt"), images_txt).unwrap();
    let clash_out = s.out();
    let table: Vec<(&str, Vec<std::ffi::OsString>, Vec<String>, &Path)> = vec![
        (
            "sfm --text, OUTPUT/0-txt a file",
            {
                let mut a = sfm(&sfm_taken);
                a.push("--text".into());
                a
            },
            vec![
                "0-txt".into(),
                "is a file, expected a model directory".into(),
            ],
            &sfm_taken,
        ),
        (
            "triangulate --text, OUTPUT-txt a file",
            {
                let mut a = triangulate(&tri_taken.join("tri"), &images);
                a.push("--text".into());
                a
            },
            vec![
                "tri-txt".into(),
                "is a file, expected a model directory".into(),
            ],
            &tri_taken,
        ),
        (
            "render --out holds a user's file",
            render(&renders),
            vec!["holds notes.txt".into(), "would delete".into()],
            &renders,
        ),
        (
            "render --out is a file",
            render(&render_file),
            vec![
                "render-file/out".into(),
                "is a file, expected a directory".into(),
            ],
            &render_file_dir,
        ),
        (
            "render two images of one PNG name",
            args!["render", "--cpu", "--model", clash, "--out", clash_out],
            vec!["garden_00.png and garden_00.jpg would both be written as garden_00.png".into()],
            &clash_out,
        ),
        (
            "sfm --output = --images",
            sfm(&images),
            vec!["--output".into(), "is the --images directory".into()],
            &images,
        ),
        (
            "sfm --output inside --images",
            sfm(&images.join("sparse")),
            vec!["lies inside the --images directory".into()],
            &images,
        ),
        (
            "sfm --output = --database",
            sfm(&db),
            vec!["is the --database file".into()],
            &data,
        ),
        (
            "triangulate --output = --database",
            triangulate(&db, &images),
            vec!["is the --database file".into()],
            &data,
        ),
        (
            "triangulate --output inside --images",
            triangulate(&images.join("tri"), &images),
            vec!["lies inside the --images directory".into()],
            &images,
        ),
        (
            "triangulate --output = --images",
            triangulate(&images, &images),
            vec!["is the --images directory".into()],
            &images,
        ),
        (
            "render --out = --model",
            render(&pinhole),
            vec!["is the --model directory".into()],
            &pinhole,
        ),
        (
            "render --out inside --model",
            render(&pinhole.join("renders")),
            vec!["lies inside the --model directory".into()],
            &pinhole,
        ),
        (
            "render --out = --splats",
            render(&splats),
            vec!["is the --splats file".into()],
            &splats_dir,
        ),
        (
            "quality --html = the mesh",
            args!["quality", mesh, "--html", mesh],
            vec!["--html".into(), "is the mesh file".into()],
            &mesh_dir,
        ),
        (
            "quality --html = --tets",
            args!["quality", mesh, "--tets", tets, "--html", tets],
            vec!["is the --tets file".into()],
            &mesh_dir,
        ),
        (
            "train --output = --model",
            train(&model, &model),
            vec!["is the --model directory".into()],
            &model,
        ),
        (
            "train --output inside --model",
            train(&model, &model.join("run")),
            vec!["lies inside the --model directory".into()],
            &model,
        ),
        (
            "train --output = --images",
            train(&model, &images),
            vec!["is the --images directory".into()],
            &images,
        ),
        (
            "train --output inside --images",
            train(&model, &images.join("run")),
            vec!["lies inside the --images directory".into()],
            &images,
        ),
        (
            "train --model is OUTPUT/sparse",
            train(&run_model, &run),
            vec!["--model".into(), "would be overwritten".into()],
            &run,
        ),
    ];
    table
        .into_iter()
        .map(|(name, a, expect, keep)| {
            let expect: Vec<&str> = expect.iter().map(String::as_str).collect();
            Case::new(format!("output {name}"), a, &expect).keep(keep)
        })
        .collect()
}
