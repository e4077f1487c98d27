//! The CGAL bridge against independent f64 geometry: orientation determinants, brute-force empty
//! spheres, volumes, Euler characteristic, triangle angles and edge ratios.

use glomesh::bridge::cgal::{
    check_tetrahedralization, delaunay_3, delaunay_3_with, face_predicates, Delaunay3Options,
    DuplicatePoint, FaceClasses, DEFAULT_CAP_THRESHOLD_COS, DEFAULT_NEEDLE_THRESHOLD,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::{HashMap, HashSet};

fn random_points(n: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| [rng.gen(), rng.gen(), rng.gen()]).collect()
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
/// Six times the signed volume: (b−a)·((c−a)×(d−a)), positive for CGAL's positive orientation.
fn det(p: &[[f64; 3]], t: [u32; 4]) -> f64 {
    let [a, b, c, d] = t.map(|i| p[i as usize]);
    dot(sub(b, a), cross(sub(c, a), sub(d, a)))
}

/// Circumcentre and squared radius of a tet, solving 2(b−a)·x = |b|²−|a|² etc. by Cramer's rule.
fn circumsphere(p: &[[f64; 3]], t: [u32; 4]) -> ([f64; 3], f64) {
    let [a, b, c, d] = t.map(|i| p[i as usize]);
    let (u, v, w) = (sub(b, a), sub(c, a), sub(d, a));
    let (uu, vv, ww) = (dot(u, u), dot(v, v), dot(w, w));
    let vxw = cross(v, w);
    let wxu = cross(w, u);
    let uxv = cross(u, v);
    let denom = 2.0 * dot(u, vxw);
    let x: [f64; 3] = std::array::from_fn(|k| (uu * vxw[k] + vv * wxu[k] + ww * uxv[k]) / denom);
    ([a[0] + x[0], a[1] + x[1], a[2] + x[2]], dot(x, x))
}

/// Faces of a tet set keyed by sorted vertex triple, with their multiplicity.
fn face_counts(tets: &[[u32; 4]]) -> HashMap<[u32; 3], usize> {
    let mut faces = HashMap::new();
    for t in tets {
        for skip in 0..4 {
            let mut f: Vec<u32> = (0..4).filter(|&k| k != skip).map(|k| t[k]).collect();
            f.sort_unstable();
            *faces.entry([f[0], f[1], f[2]]).or_insert(0) += 1;
        }
    }
    faces
}

/// V − E + F − T for the tets (1 for a triangulated 3-ball), and the boundary face count.
fn euler_characteristic(tets: &[[u32; 4]]) -> (i64, usize) {
    let faces = face_counts(tets);
    let mut edges = HashSet::new();
    let mut vertices = HashSet::new();
    for t in tets {
        for i in 0..4 {
            vertices.insert(t[i]);
            for j in i + 1..4 {
                edges.insert((t[i].min(t[j]), t[i].max(t[j])));
            }
        }
    }
    let boundary = faces.values().filter(|&&c| c == 1).count();
    let chi = vertices.len() as i64 - edges.len() as i64 + faces.len() as i64 - tets.len() as i64;
    (chi, boundary)
}

#[test]
fn random_1k_is_valid_positive_and_euler_consistent() {
    let points = random_points(1000, 7);
    let dt = delaunay_3(&points).expect("triangulation");
    assert_eq!(dt.dimension, 3);
    assert_eq!(dt.is_valid, Some(true));
    assert_eq!(dt.num_vertices, 1000);
    assert!(dt.duplicates.is_empty());
    for &t in &dt.finite_tets {
        assert!(det(&points, t) > 0.0, "tet {t:?} not positively oriented");
    }
    let per_point = dt.finite_tets.len() as f64 / 1000.0;
    // ≈ 6.77 per point in the bulk of a Poisson set; the cube's boundary pulls 1k points lower.
    assert!(
        (6.0..6.8).contains(&per_point),
        "{per_point} tets per point"
    );
    let (chi, boundary) = euler_characteristic(&dt.finite_tets);
    assert_eq!(chi, 1, "V - E + F - T of a 3-ball");
    assert_eq!(boundary, dt.num_hull_facets);
    // Every point is a vertex of some tet.
    let used: HashSet<u32> = dt.finite_tets.iter().flatten().copied().collect();
    assert_eq!(used.len(), 1000);

    let check = check_tetrahedralization(&points, &dt.finite_tets).expect("check");
    assert_eq!(check.num_local_problems(), 0, "{check:?}");
    assert!(check.same_tets_as_cgal && check.same_count_as_cgal() && check.is_delaunay());
    assert_eq!(check.boundary_faces, boundary);
    assert_eq!(
        check.interior_faces,
        (4 * dt.finite_tets.len() - boundary) / 2
    );
}

#[test]
fn random_200_circumspheres_are_empty() {
    let points = random_points(200, 11);
    let dt = delaunay_3(&points).expect("triangulation");
    assert_eq!(dt.is_valid, Some(true));
    let mut violations = 0;
    for &t in &dt.finite_tets {
        let (centre, r2) = circumsphere(&points, t);
        for (i, &p) in points.iter().enumerate() {
            if t.contains(&(i as u32)) {
                continue;
            }
            let d = sub(p, centre);
            if dot(d, d) < r2 * (1.0 - 1e-9) {
                violations += 1;
            }
        }
    }
    assert_eq!(violations, 0);
}

#[test]
fn grid_4x4x4_is_valid_and_fills_the_cube() {
    // Co-spherical everywhere (each unit cube's 8 corners): CGAL must still give a valid answer.
    let mut points = Vec::new();
    for i in 0..4 {
        for j in 0..4 {
            for k in 0..4 {
                points.push([i as f64, j as f64, k as f64]);
            }
        }
    }
    let dt = delaunay_3(&points).expect("triangulation");
    assert_eq!(dt.is_valid, Some(true));
    assert_eq!(dt.num_vertices, 64);
    let mut volume = 0.0;
    for &t in &dt.finite_tets {
        let d = det(&points, t);
        assert!(d > 0.0, "tet {t:?} has volume {d}");
        volume += d / 6.0;
    }
    assert!((volume - 27.0).abs() < 1e-12, "volume {volume}");
    let (chi, boundary) = euler_characteristic(&dt.finite_tets);
    assert_eq!(chi, 1);
    // Each of the 6 sides is a 4×4 point grid triangulated into 18 triangles.
    assert_eq!(boundary, 6 * 18);
    let check = check_tetrahedralization(&points, &dt.finite_tets).expect("check");
    assert_eq!(check.num_local_problems(), 0, "{check:?}");
    assert!(check.is_delaunay() && check.same_tets_as_cgal);
}

#[test]
fn duplicates_are_reported_against_the_smallest_index() {
    let mut points = random_points(50, 3);
    points[10] = [0.0, 0.5, 0.5];
    points.push(points[3]); // 50 → 3
    points.push(points[7]); // 51 → 7
    points.push(points[3]); // 52 → 3
    points.push([-0.0, 0.5, 0.5]); // 53 → 10: −0 equals +0
    let dt = delaunay_3(&points).expect("triangulation");
    assert_eq!(dt.is_valid, Some(true));
    assert_eq!(dt.num_vertices, 50);
    let expected =
        [(50, 3), (51, 7), (52, 3), (53, 10)].map(|(index, kept)| DuplicatePoint { index, kept });
    assert_eq!(dt.duplicates, expected);
    let used: HashSet<u32> = dt.finite_tets.iter().flatten().copied().collect();
    assert_eq!(used, (0..50).collect::<HashSet<u32>>());

    // Many duplicates scattered through the input: each kept index is the smallest of its group.
    let base = random_points(300, 4);
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let many: Vec<[f64; 3]> = (0..900).map(|_| base[rng.gen_range(0..300)]).collect();
    let mut first: HashMap<[u64; 3], u32> = HashMap::new();
    let mut expected = Vec::new();
    for (i, p) in many.iter().enumerate() {
        let kept = *first.entry(p.map(f64::to_bits)).or_insert(i as u32);
        if kept != i as u32 {
            expected.push(DuplicatePoint {
                index: i as u32,
                kept,
            });
        }
    }
    let dt_many = delaunay_3(&many).expect("triangulation");
    assert_eq!(dt_many.num_vertices, first.len());
    assert_eq!(dt_many.duplicates, expected);
    assert_eq!(dt_many.is_valid, Some(true));

    // A tet naming a duplicate instead of its kept copy is the same tet.
    let mut renamed = dt.finite_tets.clone();
    for t in &mut renamed {
        for v in t.iter_mut() {
            if *v == 3 {
                *v = 52;
            }
        }
    }
    let check = check_tetrahedralization(&points, &renamed).expect("check");
    assert!(check.same_tets_as_cgal && check.is_delaunay(), "{check:?}");
}

#[test]
fn degenerate_inputs_are_clear_errors() {
    let coplanar: Vec<[f64; 3]> = (0..10)
        .map(|i| [i as f64, (i * i % 7) as f64, 0.0])
        .collect();
    let e = delaunay_3(&coplanar).expect_err("coplanar").to_string();
    assert!(e.contains("dimension 2") && e.contains("coplanar"), "{e}");

    let collinear: Vec<[f64; 3]> = (0..5).map(|i| [i as f64, 2.0 * i as f64, 0.5]).collect();
    let e = delaunay_3(&collinear).expect_err("collinear").to_string();
    assert!(e.contains("dimension 1"), "{e}");

    let three = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    assert!(delaunay_3(&three).is_err());
    let same = [[1.0, 2.0, 3.0]; 6];
    let e = delaunay_3(&same).expect_err("one point").to_string();
    assert!(e.contains("dimension 0") && e.contains("1 distinct"), "{e}");
    let e = delaunay_3(&[]).expect_err("empty").to_string();
    assert!(e.contains("dimension -1"), "{e}");

    let mut with_nan = random_points(20, 5);
    with_nan[13][1] = f64::NAN;
    let e = delaunay_3(&with_nan).expect_err("nan").to_string();
    assert!(e.contains("point 13") && e.contains("non-finite"), "{e}");
    with_nan[13][1] = f64::INFINITY;
    assert!(delaunay_3(&with_nan).is_err());
    assert!(check_tetrahedralization(&with_nan, &[[0, 1, 2, 3]]).is_err());

    let points = random_points(20, 5);
    let e = check_tetrahedralization(&points, &[[0, 1, 2, 3], [0, 1, 2, 20]])
        .expect_err("out of range")
        .to_string();
    assert!(e.contains("tet 1"), "{e}");

    // Skipping validation gives the same tets.
    let a = delaunay_3(&points).expect("validated");
    let b = delaunay_3_with(&points, &Delaunay3Options { validate: false }).expect("unvalidated");
    assert_eq!(b.is_valid, None);
    assert_eq!(a.finite_tets, b.finite_tets);
}

fn read_xyz(text: &str) -> Vec<[f64; 3]> {
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l
                .split_whitespace()
                .take(3)
                .map(|s| s.parse().expect("number in fixture"))
                .collect();
            [v[0], v[1], v[2]]
        })
        .collect()
}

#[test]
fn kitten_points_are_triangulated_validly() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/cgal/kitten.xyz");
    let points = read_xyz(&std::fs::read_to_string(path).expect("kitten fixture"));
    assert_eq!(points.len(), 5210);
    let distinct: HashSet<[u64; 3]> = points
        .iter()
        .map(|p| p.map(|c| (c + 0.0).to_bits()))
        .collect();
    let dt = delaunay_3(&points).expect("triangulation");
    assert_eq!(dt.is_valid, Some(true));
    assert_eq!(dt.num_vertices, distinct.len());
    assert_eq!(dt.duplicates.len(), points.len() - distinct.len());
    for &t in &dt.finite_tets {
        assert!(det(&points, t) > 0.0);
    }
    let (chi, boundary) = euler_characteristic(&dt.finite_tets);
    assert_eq!(chi, 1);
    assert_eq!(boundary, dt.num_hull_facets);
    let check = check_tetrahedralization(&points, &dt.finite_tets).expect("check");
    assert!(check.is_delaunay() && check.same_tets_as_cgal, "{check:?}");
    println!(
        "kitten: {} points, {} distinct, {} finite tets, {} hull facets",
        points.len(),
        dt.num_vertices,
        dt.finite_tets.len(),
        dt.num_hull_facets
    );
}

/// Two tets sharing a face whose opposite vertices' segment crosses that face's interior, i.e. a
/// pair a 2-3 flip can replace; decided with f64 orientations and a margin.
fn find_flippable_pair(
    points: &[[f64; 3]],
    tets: &[[u32; 4]],
) -> Option<(usize, usize, [u32; 3], u32, u32)> {
    let mut by_face: HashMap<[u32; 3], Vec<usize>> = HashMap::new();
    for (i, t) in tets.iter().enumerate() {
        for skip in 0..4 {
            let mut f: Vec<u32> = (0..4).filter(|&k| k != skip).map(|k| t[k]).collect();
            f.sort_unstable();
            by_face.entry([f[0], f[1], f[2]]).or_default().push(i);
        }
    }
    let mut faces: Vec<_> = by_face.into_iter().filter(|(_, v)| v.len() == 2).collect();
    faces.sort_unstable();
    for (f, v) in faces {
        let opp = |t: usize| {
            *tets[t]
                .iter()
                .find(|x| !f.contains(x))
                .expect("opposite vertex")
        };
        let (d, e) = (opp(v[0]), opp(v[1]));
        let s = [
            det(points, [d, e, f[0], f[1]]),
            det(points, [d, e, f[1], f[2]]),
            det(points, [d, e, f[2], f[0]]),
        ];
        if s.iter().all(|&x| x > 1e-6) || s.iter().all(|&x| x < -1e-6) {
            return Some((v[0], v[1], f, d, e));
        }
    }
    None
}

fn positively(points: &[[f64; 3]], mut t: [u32; 4]) -> [u32; 4] {
    if det(points, t) < 0.0 {
        t.swap(0, 1);
    }
    t
}

#[test]
fn check_reports_corrupted_tetrahedralizations() {
    let points = random_points(200, 13);
    let dt = delaunay_3(&points).expect("triangulation");
    let cgal = dt.finite_tets.clone();

    // Inverted tet.
    let mut inverted = cgal.clone();
    inverted[5].swap(1, 2);
    let c = check_tetrahedralization(&points, &inverted).expect("check");
    assert_eq!(c.non_positive_tets, 1, "{c:?}");
    assert_eq!(
        c.non_manifold_faces + c.folded_faces + c.non_delaunay_faces,
        0,
        "{c:?}"
    );
    assert!(c.same_tets_as_cgal && !c.is_delaunay());

    // 2-3 flip of a Delaunay pair: still a valid tetrahedralization, no longer Delaunay.
    let (ta, tb, f, d, e) = find_flippable_pair(&points, &cgal).expect("a flippable pair");
    let mut flipped: Vec<[u32; 4]> = cgal
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != ta && i != tb)
        .map(|(_, &t)| t)
        .collect();
    for k in 0..3 {
        flipped.push(positively(&points, [f[k], f[(k + 1) % 3], d, e]));
    }
    let c = check_tetrahedralization(&points, &flipped).expect("check");
    assert_eq!(
        c.non_positive_tets + c.non_manifold_faces + c.folded_faces,
        0,
        "{c:?}"
    );
    // The three new faces around edge de share one 5-point in-sphere sign: all fail together.
    assert!(c.non_delaunay_faces >= 3, "{c:?}");
    assert_eq!(c.num_tets, dt.finite_tets.len() + 1);
    assert!(!c.same_count_as_cgal() && !c.same_tets_as_cgal && !c.is_delaunay());
    assert_eq!(c.unreferenced_vertices, Some(0));

    // A tet listed twice: its faces are used 3 times (interior) or twice from one side (boundary).
    let mut doubled = cgal.clone();
    doubled.push(cgal[0]);
    let c = check_tetrahedralization(&points, &doubled).expect("check");
    assert!(c.non_manifold_faces + c.folded_faces == 4, "{c:?}");
    assert!(!c.is_delaunay());

    // A missing tet leaves a hole: boundary no longer the hull.
    // Whichever tet goes (one touching the hull or one deep inside), some boundary face leaves it.
    for missing in [0, cgal.len() / 2, cgal.len() - 1] {
        let mut holed = cgal.clone();
        holed.remove(missing);
        let c = check_tetrahedralization(&points, &holed).expect("check");
        assert_eq!(c.num_local_problems(), 0);
        assert!(c.off_hull_boundary_faces >= Some(1), "{c:?}");
        assert!(!c.is_delaunay() && !c.same_count_as_cgal());
    }
    let c = check_tetrahedralization(&points, &cgal).expect("check");
    assert_eq!(c.off_hull_boundary_faces, Some(0));
}

/// Independent classes: zero cross product (exact for these small integer-ish inputs), edge ratio,
/// largest angle from the law of cosines.
fn classes_f64(p: [[f64; 3]; 3], needle: f64, cap_cos: f64) -> FaceClasses {
    let e = [sub(p[1], p[0]), sub(p[2], p[1]), sub(p[0], p[2])];
    let len = e.map(|v| dot(v, v).sqrt());
    let n = cross(e[0], e[2]);
    let degenerate = dot(n, n) == 0.0;
    let (lmin, lmax) = (
        len.iter().cloned().fold(f64::MAX, f64::min),
        len.iter().cloned().fold(0.0, f64::max),
    );
    let needle_f = lmin == 0.0 || lmax >= needle * lmin;
    let cap = lmin > 0.0
        && (0..3).any(|k| {
            // angle at vertex k between edges to the other two vertices
            let a = sub(p[(k + 1) % 3], p[k]);
            let b = sub(p[(k + 2) % 3], p[k]);
            dot(a, b) / (dot(a, a).sqrt() * dot(b, b).sqrt()) <= cap_cos
        });
    FaceClasses {
        degenerate,
        needle: needle_f,
        cap,
    }
}

#[test]
fn face_predicates_match_hand_made_triangles() {
    let r = 5f64.to_radians();
    let vertices = vec![
        // 0-2 equilateral
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.5, 3f64.sqrt() / 2.0, 0.0],
        // 3-5 collinear
        [0.0, 0.0, 1.0],
        [1.0, 1.0, 1.0],
        [3.0, 3.0, 1.0],
        // 6-8 needle: edges 20, 1, √401
        [0.0, 0.0, 2.0],
        [20.0, 0.0, 2.0],
        [20.0, 1.0, 2.0],
        // 9-11 cap: apex angle 170° at vertex 9
        [0.0, 0.0, 3.0],
        [r.cos(), r.sin(), 3.0],
        [-r.cos(), r.sin(), 3.0],
    ];
    let faces = vec![
        [0, 1, 2],
        [3, 4, 5],
        [6, 7, 8],
        [9, 10, 11],
        [2, 1, 0], // same triangle, opposite orientation, sharing all edges with face 0
        [0, 0, 1], // repeated index: zero-length edge
        [9, 11, 10],
    ];
    let got = face_predicates(
        &vertices,
        &faces,
        DEFAULT_NEEDLE_THRESHOLD,
        DEFAULT_CAP_THRESHOLD_COS,
    )
    .expect("predicates");
    let none = FaceClasses::default();
    assert_eq!(got[0], none);
    assert!(got[1].degenerate, "{:?}", got[1]);
    assert_eq!(
        got[2],
        FaceClasses {
            needle: true,
            ..none
        }
    );
    assert_eq!(got[3], FaceClasses { cap: true, ..none });
    assert_eq!(got[4], none);
    assert_eq!(
        got[5],
        FaceClasses {
            degenerate: true,
            needle: true,
            cap: false
        }
    );
    assert_eq!(got[6], got[3]);
    for (f, g) in faces.iter().zip(&got) {
        let expected = classes_f64(
            f.map(|i| vertices[i as usize]),
            DEFAULT_NEEDLE_THRESHOLD,
            DEFAULT_CAP_THRESHOLD_COS,
        );
        assert_eq!(*g, expected, "face {f:?}");
    }
    // The 170° cap stops being one when the threshold angle passes 170°.
    let stricter = face_predicates(&vertices, &[[9, 10, 11]], 10.0, 175f64.to_radians().cos())
        .expect("predicates");
    assert!(!stricter[0].cap);
    // The needle with ratio ~20 stops being one above 20.03.
    let looser = face_predicates(&vertices, &[[6, 7, 8]], 21.0, -1.0).expect("predicates");
    assert!(!looser[0].needle && !looser[0].cap);
}

#[test]
fn face_predicates_match_f64_on_random_skinny_triangles() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    for f in 0..2000u32 {
        let a: [f64; 3] = [rng.gen(), rng.gen(), rng.gen()];
        let b: [f64; 3] = [rng.gen(), rng.gen(), rng.gen()];
        // c near the segment ab (caps) or near a (needles), at random scales
        let t: f64 = rng.gen_range(-0.2..1.2);
        let off = 10f64.powf(rng.gen_range(-4.0..0.0));
        let jitter: [f64; 3] = [
            rng.gen_range(-off..off),
            rng.gen_range(-off..off),
            rng.gen_range(-off..off),
        ];
        let c = std::array::from_fn(|k| a[k] + t * (b[k] - a[k]) + jitter[k]);
        vertices.extend([a, b, c]);
        faces.push([3 * f, 3 * f + 1, 3 * f + 2]);
    }
    let got = face_predicates(
        &vertices,
        &faces,
        DEFAULT_NEEDLE_THRESHOLD,
        DEFAULT_CAP_THRESHOLD_COS,
    )
    .expect("predicates");
    let (mut needles, mut caps, mut compared) = (0, 0, 0);
    for (f, g) in faces.iter().zip(&got) {
        let p = f.map(|i| vertices[i as usize]);
        // Skip triangles within 1e-6 (relative) of either threshold, where f64 rounding may flip.
        let near = |th_needle: f64, th_cap: f64| classes_f64(p, th_needle, th_cap);
        let e = near(DEFAULT_NEEDLE_THRESHOLD, DEFAULT_CAP_THRESHOLD_COS);
        let lo = near(
            DEFAULT_NEEDLE_THRESHOLD * (1.0 - 1e-6),
            DEFAULT_CAP_THRESHOLD_COS + 1e-6,
        );
        let hi = near(
            DEFAULT_NEEDLE_THRESHOLD * (1.0 + 1e-6),
            DEFAULT_CAP_THRESHOLD_COS - 1e-6,
        );
        if lo != hi {
            continue;
        }
        compared += 1;
        assert_eq!((g.needle, g.cap), (e.needle, e.cap), "face {f:?} {p:?}");
        assert!(!g.degenerate);
        needles += g.needle as usize;
        caps += g.cap as usize;
    }
    assert!(
        compared > 1900 && needles > 100 && caps > 100,
        "{compared} {needles} {caps}"
    );
}

#[test]
fn face_predicates_reject_bad_input() {
    let v = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let e = face_predicates(&v, &[[0, 1, 2], [0, 1, 3]], 10.0, -0.9)
        .expect_err("index")
        .to_string();
    assert!(e.contains("face 1"), "{e}");
    assert!(face_predicates(&v, &[[0, 1, 2]], 0.5, -0.9).is_err());
    assert!(face_predicates(&v, &[[0, 1, 2]], 10.0, 0.5).is_err());
    assert!(face_predicates(&v, &[[0, 1, 2]], 10.0, f64::NAN).is_err());
    assert!(face_predicates(
        &[[0.0, f64::NAN, 0.0], v[1], v[2]],
        &[[0, 1, 2]],
        10.0,
        -0.9
    )
    .is_err());
    assert_eq!(face_predicates(&v, &[], 10.0, -0.9).expect("empty"), vec![]);
}

#[test]
fn check_of_coplanar_points_reports_flat_tets_without_a_reference() {
    let points = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
    ];
    let c = check_tetrahedralization(&points, &[[0, 1, 2, 3]]).expect("check");
    assert_eq!(c.non_positive_tets, 1);
    assert_eq!(c.boundary_faces, 4);
    assert_eq!(
        (
            c.cgal_num_tets,
            c.unreferenced_vertices,
            c.off_hull_boundary_faces
        ),
        (None, None, None)
    );
    assert!(!c.is_delaunay() && !c.same_tets_as_cgal);
}
