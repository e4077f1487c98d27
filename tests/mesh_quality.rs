//! Quality report on hand-made meshes with known answers, and on the fandisk fixture.

mod support;

use glomesh::mesh::quality::{is_collinear_exact, tet_quality, triangle_mean_ratio};
use glomesh::mesh::{quality_report, read_mesh, tet_mean_ratio, QualityOptions, TriMesh};

fn report(positions: Vec<[f64; 3]>, faces: Vec<[u32; 3]>) -> glomesh::mesh::QualityReport {
    quality_report(&TriMesh::new(positions, faces), &QualityOptions::default())
}

fn cube() -> TriMesh {
    let positions: Vec<[f64; 3]> = (0..8)
        .map(|k| [(k & 1) as f64, ((k >> 1) & 1) as f64, ((k >> 2) & 1) as f64])
        .collect();
    // Two triangles per side, counter-clockwise from outside.
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let faces = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    TriMesh::new(positions, faces)
}

#[test]
fn equilateral_triangle() {
    let h = 3f64.sqrt() / 2.0;
    let r = report(
        vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, h, 0.0]],
        vec![[0, 1, 2]],
    );
    assert!((r.s3.min - 1.0).abs() < 1e-12 && (r.s3.mean - 1.0).abs() < 1e-12);
    assert_eq!(r.s3.histogram, vec![0, 0, 0, 0, 0, 0, 0, 0, 0, 1]);
    assert_eq!(
        (
            r.degenerate.collinear,
            r.degenerate.needle,
            r.degenerate.cap
        ),
        (0, 0, 0)
    );
    assert_eq!(
        (r.boundary_edges, r.non_manifold_edges, r.components),
        (3, 0, 1)
    );
    assert_eq!((r.vertex_count, r.face_count), (3, 1));
}

#[test]
fn needle_cap_and_collinear_are_classified() {
    let positions = vec![
        // needle: edges 1, ≈10.01, ≈10.01
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.5, 10.0, 0.0],
        // cap: apex angle 2·atan(1/0.05) ≈ 174.3°, edge ratio ≈ 2
        [0.0, 0.0, 5.0],
        [2.0, 0.0, 5.0],
        [1.0, 0.05, 5.0],
        // exactly collinear
        [0.0, 0.0, 9.0],
        [1.0, 1.0, 10.0],
        [2.0, 2.0, 11.0],
        // almost collinear: not zero area, so a cap, not collinear
        [0.0, 0.0, 20.0],
        [1.0, 0.0, 20.0],
        [2.0, 1e-12, 20.0],
        // just below the needle threshold: edges 1, ≈9.51, ≈9.51 (ratio 9.51 < 10); angles < 160°
        [0.0, 0.0, 30.0],
        [1.0, 0.0, 30.0],
        [0.5, 9.5, 30.0],
    ];
    let faces = vec![[0, 1, 2], [3, 4, 5], [6, 7, 8], [9, 10, 11], [12, 13, 14]];
    let r = report(positions, faces);
    assert_eq!(r.degenerate.collinear, 1);
    assert_eq!(r.degenerate.needle, 1);
    assert_eq!(r.degenerate.cap, 2);
    assert!((r.degenerate.fraction - 4.0 / 5.0).abs() < 1e-12);
    assert_eq!(r.degenerate.needle_ratio, 10.0);
    assert_eq!(r.degenerate.cap_angle_deg, 160.0);
    assert!(r.degenerate.collinear_test.contains("orient2d"));
    assert_eq!(r.s3.min, 0.0);
    assert_eq!(r.components, 5);
    // The exact predicate separates exact zero from 1e-12.
    assert!(is_collinear_exact([
        [0.0, 0.0, 9.0],
        [1.0, 1.0, 10.0],
        [2.0, 2.0, 11.0]
    ]));
    assert!(!is_collinear_exact([
        [0.0, 0.0, 20.0],
        [1.0, 0.0, 20.0],
        [2.0, 1e-12, 20.0]
    ]));
    assert!(is_collinear_exact([
        [1.0, 2.0, 3.0],
        [1.0, 2.0, 3.0],
        [4.0, 5.0, 6.0]
    ]));
}

#[test]
fn thresholds_are_options() {
    let positions = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 9.5, 0.0]];
    let opts = QualityOptions {
        needle_ratio: 5.0,
        cap_angle_deg: 170.0,
        s3_bins: 4,
        gaussian_count: Some(2),
        ..Default::default()
    };
    let r = quality_report(&TriMesh::new(positions, vec![[0, 1, 2]]), &opts);
    assert_eq!(r.degenerate.needle, 1);
    assert_eq!(r.degenerate.needle_ratio, 5.0);
    assert_eq!(r.s3.histogram.len(), 4);
    assert_eq!(r.faces_per_gaussian, Some(0.5));
}

#[test]
fn cube_is_closed_with_known_s3() {
    let m = cube();
    assert!(
        (m.signed_volume() - 1.0).abs() < 1e-12,
        "cube faces point outward"
    );
    let r = quality_report(&m, &QualityOptions::default());
    assert_eq!((r.vertex_count, r.face_count), (8, 12));
    assert_eq!(
        (r.boundary_edges, r.non_manifold_edges, r.components),
        (0, 0, 1)
    );
    // Right isosceles triangle: 4√3·(1/2)/(1 + 1 + 2) = √3/2.
    let s3 = 3f64.sqrt() / 2.0;
    assert!((r.s3.min - s3).abs() < 1e-12 && (r.s3.mean - s3).abs() < 1e-12);
    assert_eq!(r.s3.histogram[8], 12);
    assert_eq!(r.gradation.pairs, 18);
    assert_eq!(
        (r.gradation.mean, r.gradation.p99, r.gradation.max),
        (1.0, 1.0, 1.0)
    );
    assert_eq!(r.degenerate.fraction, 0.0);
}

#[test]
fn open_mesh_two_components_and_non_manifold_edge() {
    let mut open = cube();
    open.faces.pop();
    let r = quality_report(&open, &QualityOptions::default());
    assert_eq!(
        (r.boundary_edges, r.non_manifold_edges, r.components),
        (3, 0, 1)
    );

    let mut two = cube();
    let n = two.positions.len() as u32;
    two.positions
        .extend(cube().positions.iter().map(|p| [p[0] + 5.0, p[1], p[2]]));
    two.faces
        .extend(cube().faces.iter().map(|f| f.map(|v| v + n)));
    let r = quality_report(&two, &QualityOptions::default());
    assert_eq!(
        (r.boundary_edges, r.non_manifold_edges, r.components),
        (0, 0, 2)
    );

    // Three triangles on edge (0, 1): one non-manifold edge, 6 boundary edges.
    let positions = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.5, 1.0, 0.0],
        [0.5, -1.0, 0.0],
        [0.5, 0.0, 1.0],
    ];
    let r = report(positions, vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]]);
    assert_eq!(
        (r.boundary_edges, r.non_manifold_edges, r.components),
        (6, 1, 1)
    );
    // The 3 pairs around the non-manifold edge all count towards gradation.
    assert_eq!(r.gradation.pairs, 3);
}

#[test]
fn gradation_of_two_faces() {
    // Areas 0.5 and 2 on a shared edge: h ratio √(2/0.5) = 2.
    let positions = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.5, -4.0, 0.0],
    ];
    let r = report(positions, vec![[0, 1, 2], [1, 0, 3]]);
    assert_eq!(r.gradation.pairs, 1);
    for v in [r.gradation.mean, r.gradation.p99, r.gradation.max] {
        assert!((v - 2.0).abs() < 1e-12, "gradation {v}");
    }
    // A zero-area neighbour is counted apart, not as an infinite ratio.
    let positions = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [2.0, 0.0, 0.0],
    ];
    let r = report(positions, vec![[0, 1, 2], [1, 0, 3]]);
    assert_eq!(
        (r.gradation.pairs, r.gradation.pairs_with_zero_area),
        (0, 1)
    );
    assert_eq!(r.degenerate.collinear, 1);
}

#[test]
fn invalid_faces_are_counted_not_panicking() {
    let positions = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [f64::NAN, 0.0, 0.0],
    ];
    let r = report(positions, vec![[0, 1, 2], [0, 1, 3], [0, 1, 7]]);
    assert_eq!(
        (r.faces_out_of_range, r.faces_non_finite, r.face_count),
        (1, 1, 3)
    );
    assert_eq!(r.s3.histogram.iter().sum::<u64>(), 1);
    assert_eq!(r.boundary_edges, 3);
    let json = serde_json::to_string(&r).expect("report serializes");
    assert!(json.contains("\"needle_ratio\":10.0"));
}

#[test]
fn triangle_and_tet_mean_ratios() {
    assert_eq!(triangle_mean_ratio([[0.0; 3]; 3]), 0.0);
    let regular = [
        [1.0, 1.0, 1.0],
        [1.0, -1.0, -1.0],
        [-1.0, 1.0, -1.0],
        [-1.0, -1.0, 1.0],
    ];
    assert!((tet_mean_ratio(regular) - 1.0).abs() < 1e-12);
    assert!((tet_mean_ratio(regular.map(|p| p.map(|c| 7.0 * c + 3.0))) - 1.0).abs() < 1e-12);
    let flat = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
    ];
    assert_eq!(tet_mean_ratio(flat), 0.0);
    // Kuhn tet (0, e1, e1+e2, e1+e2+e3): V = 1/6, Σl² = 10 → 12·(1/2)^(2/3)/10.
    let kuhn = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [1.0, 1.0, 1.0],
    ];
    assert!((tet_mean_ratio(kuhn) - 1.2 * 0.5f64.powf(2.0 / 3.0)).abs() < 1e-12);
    let positions: Vec<[f64; 3]> = regular.iter().chain(kuhn.iter()).cloned().collect();
    let q = tet_quality(&positions, &[[0, 1, 2, 3], [4, 5, 6, 7], [0, 1, 2, 99]], 10);
    assert_eq!((q.tet_count, q.tets_skipped), (3, 1));
    assert!((q.mean - (1.0 + tet_mean_ratio(kuhn)) / 2.0).abs() < 1e-12);
    assert_eq!(q.histogram[9] + q.histogram[7], 2);
}

#[test]
fn fandisk_fixture_report() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/meshes/fandisk.off");
    let mesh = read_mesh(path).expect("fandisk reads");
    let r = quality_report(&mesh, &QualityOptions::default());
    assert_eq!((r.vertex_count, r.face_count), (6475, 12946));
    // Closed genus-0 surface: V − E + F = 2 with E = 3F/2.
    assert_eq!(
        (r.boundary_edges, r.non_manifold_edges, r.components),
        (0, 0, 1)
    );
    assert!(mesh.signed_volume() > 0.0, "fandisk faces point outward");
    assert_eq!(r.s3.histogram.iter().sum::<u64>(), 12946);
    assert!(r.s3.mean > 0.5 && r.s3.min > 0.0);
    eprintln!("{}", serde_json::to_string_pretty(&r).unwrap_or_default());
}

#[test]
fn crossing_quads_intersect_in_three_known_pairs() {
    // Quad A in z = 0 (diagonal y = x) and quad B in y = 0 (diagonal through x = 0.25 at z = 0)
    // cross along y = z = 0, x ∈ [−0.25, 0.75]: A's lower triangle (x ≥ 0 there) meets both of
    // B's, A's upper one (x ≤ 0) only B's left one.
    let positions = vec![
        [-1.0, -1.0, 0.0],
        [1.0, -1.0, 0.0],
        [1.0, 1.0, 0.0],
        [-1.0, 1.0, 0.0],
        [-0.25, 0.0, -1.0],
        [0.75, 0.0, -1.0],
        [0.75, 0.0, 1.0],
        [-0.25, 0.0, 1.0],
    ];
    let faces = vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]];
    let si = report(positions, faces).self_intersections.unwrap();
    assert_eq!(si.pairs, 3);
    assert_eq!(si.faces, 4);
    assert_eq!(si.first_pairs, vec![[0, 2], [0, 3], [1, 3]]);
}

/// Every pair of faces tested exactly, without the BVH.
fn brute_force_pairs(mesh: &TriMesh) -> Vec<[u32; 2]> {
    let n = mesh.faces.len() as u32;
    (0..n)
        .flat_map(|a| (a + 1..n).map(move |b| [a, b]))
        .filter(|&[a, b]| glomesh::mesh::self_intersect::faces_intersect(mesh, a, b))
        .collect()
}

#[test]
fn a_sphere_with_a_vertex_pushed_through_self_intersects_as_brute_force_says() {
    let mut mesh = support::icosphere(2);
    mesh.positions[0] = mesh.positions[0].map(|c| -1.6 * c);
    let si = report(mesh.positions.clone(), mesh.faces.clone())
        .self_intersections
        .unwrap();
    let reference = brute_force_pairs(&mesh);
    assert!(si.pairs >= 5, "{si:?}");
    assert_eq!(si.pairs, reference.len());
    assert_eq!(si.first_pairs, reference[..reference.len().min(10)]);
    // The untouched sphere has none; the problem is listed in the document.
    let sphere = support::icosphere(2);
    let clean = quality_report(&sphere, &QualityOptions::default());
    assert_eq!(clean.self_intersections.as_ref().unwrap().pairs, 0);
    assert_eq!(reference.len(), si.pairs);
    let doc = glomesh::mesh::report::QualityDocument::new(
        std::path::Path::new("pushed.obj"),
        quality_report(&mesh, &QualityOptions::default()),
    );
    assert!(
        doc.problems
            .iter()
            .any(|p| p.starts_with("self-intersecting:")),
        "{:?}",
        doc.problems
    );
}

#[test]
fn fandisk_does_not_self_intersect() {
    let mesh = read_mesh(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fixtures/meshes/fandisk.off"
    ))
    .unwrap();
    let si = quality_report(&mesh, &QualityOptions::default())
        .self_intersections
        .unwrap();
    assert_eq!((si.pairs, si.faces), (0, 0));
    // Every face touches its neighbours' boxes: the BVH handed over at least the adjacent pairs.
    assert!(si.candidate_pairs >= 3 * mesh.faces.len() / 2, "{si:?}");
    let off = QualityOptions {
        self_intersections: false,
        ..Default::default()
    };
    assert!(quality_report(&mesh, &off).self_intersections.is_none());
}
