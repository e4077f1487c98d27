//! Our Rust Delaunay against CGAL: exact local Delaunay checks (`check_tetrahedralization`), the
//! same tet count and, where the triangulation is unique (general position, or degenerate inputs
//! under the shared symbolic perturbation), the same tets.

use glomesh::bridge::cgal::{check_tetrahedralization, delaunay_3_with, Delaunay3Options};
use glomesh::mesh::delaunay::{
    CgalBackend, DelaunayBackend, DuplicatePoint, RustBackend, Tetrahedralization, Tetrahedralizer,
};
use glomesh::mesh::MeshError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_points(n: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| [rng.gen(), rng.gen(), rng.gen()]).collect()
}

fn grid(n: usize) -> Vec<[f64; 3]> {
    let mut out = Vec::new();
    for x in 0..n {
        for y in 0..n {
            for z in 0..n {
                out.push([x as f64, y as f64, z as f64]);
            }
        }
    }
    out
}

fn ours(points: &[[f64; 3]]) -> Tetrahedralization {
    RustBackend::default()
        .tetrahedralize(points)
        .expect("our Delaunay")
}

fn sorted_tets(tets: &[[u32; 4]]) -> Vec<[u32; 4]> {
    let mut out: Vec<[u32; 4]> = tets
        .iter()
        .map(|t| {
            let mut s = *t;
            s.sort_unstable();
            s
        })
        .collect();
    out.sort_unstable();
    out
}

/// Ours is a Delaunay triangulation (exact checks), with CGAL's count and CGAL's duplicates;
/// `same_tets` also demands CGAL's tets.
fn assert_matches_cgal(name: &str, points: &[[f64; 3]], same_tets: bool) -> Tetrahedralization {
    let t = ours(points);
    let check = check_tetrahedralization(points, &t.tets).expect("check");
    assert!(check.is_delaunay(), "{name}: not Delaunay: {check:?}");
    assert!(
        check.same_count_as_cgal(),
        "{name}: {} tets, CGAL {:?}",
        t.tets.len(),
        check.cgal_num_tets
    );
    if same_tets {
        assert!(check.same_tets_as_cgal, "{name}: tets differ from CGAL's");
    }
    let cgal = CgalBackend.tetrahedralize(points).expect("CGAL");
    assert_eq!(t.duplicates, cgal.duplicates, "{name}: duplicates");
    t
}

#[test]
fn random_points_equal_cgal() {
    for (n, seed) in [(1_000, 1), (10_000, 2)] {
        let points = random_points(n, seed);
        let t = assert_matches_cgal(&format!("random {n}"), &points, true);
        assert!(t.duplicates.is_empty());
        // Expected density of a uniform cube sample (≈ 6.3–6.8 tets per point with the hull).
        let per_point = t.tets.len() as f64 / n as f64;
        assert!(
            (5.5..7.0).contains(&per_point),
            "{per_point} tets per point"
        );
    }
}

#[test]
fn grids_match_cgal_under_the_shared_perturbation() {
    for n in [4, 10] {
        let points = grid(n);
        let t = assert_matches_cgal(&format!("grid {n}^3"), &points, true);
        // Every cube cell is split; a cube takes 5 or 6 tets, so the count is bracketed.
        let cells = (n - 1).pow(3);
        assert!(t.tets.len() >= 5 * cells && t.tets.len() <= 6 * cells);
    }
}

#[test]
fn shuffled_grid_gives_the_same_tets() {
    // The perturbed triangulation does not depend on the input (or insertion) order.
    let points = grid(5);
    let mut perm: Vec<usize> = (0..points.len()).collect();
    perm.reverse();
    perm.swap(3, 70);
    let shuffled: Vec<[f64; 3]> = perm.iter().map(|&i| points[i]).collect();
    let a = ours(&points);
    let b = ours(&shuffled);
    let b_in_original: Vec<[u32; 4]> = b
        .tets
        .iter()
        .map(|t| t.map(|v| perm[v as usize] as u32))
        .collect();
    assert!(
        sorted_tets(&a.tets) == sorted_tets(&b_in_original),
        "order changed the tets"
    );
    let seeded = RustBackend {
        options: glomesh::mesh::delaunay::RustDelaunayOptions {
            seed: 7,
            brio_min_round: 10,
        },
    }
    .tetrahedralize(&points)
    .expect("our Delaunay");
    assert!(
        sorted_tets(&a.tets) == sorted_tets(&seeded.tets),
        "seed changed the tets"
    );
}

#[test]
fn exactly_cospherical_points() {
    // All integer points with x² + y² + z² = 9² + 2² (= 85, many representations): every point on
    // one sphere, exactly, so every insphere test in the hull is zero.
    let mut sphere = Vec::new();
    let r2 = 85i64;
    for x in -9i64..=9 {
        for y in -9i64..=9 {
            for z in -9i64..=9 {
                if x * x + y * y + z * z == r2 {
                    sphere.push([x as f64, y as f64, z as f64]);
                }
            }
        }
    }
    assert!(sphere.len() > 40, "{} points", sphere.len());
    assert_matches_cgal("sphere", &sphere, true);
    // With the centre: every tet then has the centre as a vertex (a cone over the hull).
    let mut with_centre = sphere.clone();
    with_centre.push([0.0, 0.0, 0.0]);
    let t = assert_matches_cgal("sphere + centre", &with_centre, true);
    let centre = (with_centre.len() - 1) as u32;
    assert!(t.tets.iter().all(|tet| tet.contains(&centre)));
}

#[test]
fn duplicates_keep_the_smallest_index() {
    let base = random_points(300, 5);
    // Copies before and after their originals, including a triple.
    let mut points = vec![base[10], base[20]];
    points.extend_from_slice(&base);
    points.push(base[10]);
    points.push(base[299]);
    let t = assert_matches_cgal("duplicates", &points, true);
    let expected = vec![
        DuplicatePoint { index: 12, kept: 0 },
        DuplicatePoint { index: 22, kept: 1 },
        DuplicatePoint {
            index: 302,
            kept: 0,
        },
        DuplicatePoint {
            index: 303,
            kept: 301,
        },
    ];
    assert_eq!(t.duplicates, expected);
    for d in &t.duplicates {
        assert!(t.tets.iter().all(|tet| !tet.contains(&d.index)));
    }
}

fn read_xyz(text: &str) -> Vec<[f64; 3]> {
    text.lines()
        .filter_map(|line| {
            let v: Vec<f64> = line
                .split_whitespace()
                .take(3)
                .map(|t| t.parse().expect("number in kitten.xyz"))
                .collect();
            (v.len() == 3).then(|| [v[0], v[1], v[2]])
        })
        .collect()
}

#[test]
fn kitten_equals_cgal() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/cgal/kitten.xyz");
    let points = read_xyz(&std::fs::read_to_string(path).expect("kitten fixture"));
    assert_eq!(points.len(), 5210);
    let t = assert_matches_cgal("kitten", &points, true);
    let cgal = delaunay_3_with(&points, &Delaunay3Options { validate: true }).expect("CGAL");
    assert_eq!(cgal.is_valid, Some(true));
    assert_eq!(t.tets.len(), cgal.finite_tets.len());
}

#[test]
fn huge_and_tiny_coordinates_give_the_same_tets() {
    // Scaling by a power of two is exact, so the triangulation must not change; at 2^±400 the
    // in-sphere determinant (degree 5) would overflow / underflow without our internal rescaling.
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/cgal/kitten.xyz");
    let points = read_xyz(&std::fs::read_to_string(path).expect("kitten fixture"));
    let reference = sorted_tets(&ours(&points).tets);
    for factor in [2f64.powi(400), 2f64.powi(-400)] {
        let scaled: Vec<[f64; 3]> = points.iter().map(|p| p.map(|c| c * factor)).collect();
        let t = assert_matches_cgal(&format!("kitten x {factor:e}"), &scaled, true);
        assert!(
            sorted_tets(&t.tets) == reference,
            "scale {factor:e} changed the tets"
        );
    }
}

#[test]
fn backends_agree_through_the_enum() {
    let points = random_points(2_000, 9);
    let a = DelaunayBackend::Rust.tetrahedralize(&points).expect("rust");
    let b = DelaunayBackend::Cgal.tetrahedralize(&points).expect("cgal");
    assert!(
        sorted_tets(&a.tets) == sorted_tets(&b.tets),
        "Rust and CGAL tets differ"
    );
    let d = glomesh::mesh::delaunay::tetrahedralize(&points).expect("default");
    assert!(
        sorted_tets(&d.tets) == sorted_tets(&a.tets),
        "default backend differs"
    );
}

fn expect_input_error(points: &[[f64; 3]], needle: &str) {
    for backend in [DelaunayBackend::Rust, DelaunayBackend::Cgal] {
        match backend.tetrahedralize(points) {
            Err(MeshError::Input(message)) => {
                assert!(message.contains(needle), "{backend:?}: {message}")
            }
            other => panic!("{backend:?}: expected an input error, got {other:?}"),
        }
    }
}

#[test]
fn degenerate_inputs_are_errors() {
    expect_input_error(&[], "no points");
    expect_input_error(&[[1.0, 2.0, 3.0]; 10], "single distinct point");
    expect_input_error(
        &[
            [0.0, 0.0, 0.0],
            [1.0, 1.0, 1.0],
            [2.0, 2.0, 2.0],
            [0.0, 0.0, 0.0],
        ],
        "collinear",
    );
    let mut plane: Vec<[f64; 3]> = random_points(50, 3)
        .into_iter()
        .map(|p| [p[0], p[1], 0.5])
        .collect();
    expect_input_error(&plane, "coplanar");
    plane.extend_from_slice(&plane.clone());
    expect_input_error(&plane, "coplanar");
    expect_input_error(&[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], "coplanar");
    let mut bad = random_points(10, 4);
    bad[7][1] = f64::NAN;
    expect_input_error(&bad, "non-finite");
    bad[7][1] = f64::INFINITY;
    expect_input_error(&bad, "non-finite");
}

#[test]
fn smallest_valid_input_is_one_tet() {
    let points = [
        [0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, 1.0],
    ];
    let t = ours(&points);
    assert_eq!(t.tets.len(), 1);
    let [a, b, c, d] = t.tets[0].map(|v| points[v as usize]);
    let (u, v, w) = (
        [b[0] - a[0], b[1] - a[1], b[2] - a[2]],
        [c[0] - a[0], c[1] - a[1], c[2] - a[2]],
        [d[0] - a[0], d[1] - a[1], d[2] - a[2]],
    );
    let det = u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0])
        + u[2] * (v[0] * w[1] - v[1] * w[0]);
    assert!(det > 0.0, "orientation {det}");
    assert_eq!(t.duplicates, vec![DuplicatePoint { index: 4, kept: 3 }]);
}

#[test]
fn random_lattice_points_with_many_copies_match_cgal() {
    // 600 draws from a 6×6×6 lattice: most points are copies, the rest are maximally degenerate
    // (co-spherical, coplanar hull facets), in random input order.
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let points: Vec<[f64; 3]> = (0..600)
        .map(|_| {
            [
                f64::from(rng.gen_range(0..6)),
                f64::from(rng.gen_range(0..6)),
                f64::from(rng.gen_range(0..6)),
            ]
        })
        .collect();
    let t = assert_matches_cgal("lattice draws", &points, true);
    assert!(t.duplicates.len() > 300);
}

#[test]
fn nearly_cospherical_points_match_cgal() {
    // A Fibonacci sphere: all points within rounding of one sphere, so in-sphere determinants are
    // tiny and the exact fallback decides many of them.
    let n = 3_000;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let points: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = golden * i as f64;
            [r * phi.cos(), r * phi.sin(), z]
        })
        .collect();
    assert_matches_cgal("Fibonacci sphere", &points, true);
}
