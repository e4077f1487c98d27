//! Measurements for reports: `cargo run --example self_intersect_cgal -- MESH...` prints, per
//! mesh, our self-intersecting face pairs (BVH + exact tests) and CGAL's `PMP::self_intersections`
//! with the pairs where they differ and both wall times. Meshes Surface_mesh refuses
//! (non-manifold connectivity) get only our count.

use std::collections::BTreeSet;
use std::time::Instant;

use glomesh::bridge::cgal;
use glomesh::mesh::{read_mesh, self_intersect::faces_intersect, self_intersections};

fn main() {
    for path in std::env::args().skip(1) {
        let mesh = match read_mesh(&path) {
            Ok(m) => m,
            Err(e) => {
                eprintln!("error: {e}");
                continue;
            }
        };
        let t = Instant::now();
        let report = self_intersections(&mesh);
        let ours_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        match cgal::self_intersections(&mesh.positions, &mesh.faces) {
            Ok(cgal_pairs) => {
                let cgal_s = t.elapsed().as_secs_f64();
                let theirs: BTreeSet<[u32; 2]> = cgal_pairs.into_iter().collect();
                let only_cgal = theirs
                    .iter()
                    .filter(|p| !faces_intersect(&mesh, p[0], p[1]))
                    .count();
                // Pairs we count that CGAL does not: our count minus the shared ones.
                let only_ours = report.pairs - (theirs.len() - only_cgal);
                println!(
                    "{path}: {} faces, ours {} pairs ({ours_s:.3} s), CGAL {} ({cgal_s:.3} s), \
                     only ours {only_ours}, only CGAL {only_cgal}",
                    mesh.faces.len(),
                    report.pairs,
                    theirs.len()
                );
            }
            Err(e) => println!(
                "{path}: {} faces, ours {} pairs ({ours_s:.3} s), CGAL: {e}",
                mesh.faces.len(),
                report.pairs
            ),
        }
    }
}
