//! The exact face classes against CGAL's PMP predicates on triangles built to sit within a few
//! ulps of the needle and cap thresholds, in random orientations (so coordinates round): every
//! flag must agree, and the plain floating-point formulas are shown to flip some of them.

use glomesh::bridge::cgal::face_predicates;
use glomesh::mesh::face_class::{classify_face_counted, FaceThresholds};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    // Unit quaternion (w, x, y, z) rotation, in f64 (the rounding is the point).
    let [w, x, y, z] = q;
    let m = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

fn random_rotation(rng: &mut ChaCha8Rng) -> [f64; 4] {
    let q: [f64; 4] = [0; 4].map(|_| rng.gen_range(-1.0..1.0));
    let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    q.map(|c| c / n)
}

/// Plain f64 classes as a first implementation would write them: lengths with sqrt, angles
/// from normalized dot products.
fn naive(p: [[f64; 3]; 3], ratio: f64, cap_cos: f64) -> (bool, bool) {
    let e = [0, 1, 2].map(|k| [0, 1, 2].map(|c| p[(k + 1) % 3][c] - p[k][c]));
    let l = e.map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt());
    let (lmin, lmax) = (
        l.iter().cloned().fold(f64::INFINITY, f64::min),
        l.iter().cloned().fold(0.0, f64::max),
    );
    let needle = lmax >= ratio * lmin;
    let cap = (0..3).any(|k| {
        let (u, v) = (e[(k + 1) % 3], e[k].map(|x| -x));
        let d = u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
        d / (l[(k + 1) % 3] * l[k]) <= cap_cos
    });
    (needle, cap)
}

#[test]
fn borderline_triangles_agree_with_cgal_face_by_face() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let ratio = 10.0;
    let cap_cos = 160f64.to_radians().cos();
    let mut tris: Vec<[[f64; 3]; 3]> = Vec::new();
    for i in 0..20_000 {
        let scale = 10f64.powf(rng.gen_range(-3.0..3.0));
        let offset: [f64; 3] = [0; 3].map(|_| rng.gen_range(-5.0..5.0) * scale);
        let local = if i % 2 == 0 {
            // Needle: shortest edge (0,0)–(a,b) with |.| = 1/ratio·(1 + ε), longest ≈ 1.
            let eps = rng.gen_range(-4e-16..4e-16);
            let t = rng.gen_range(1.2..1.5f64);
            let s = (1.0 + eps) / ratio;
            [
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [s * t.cos(), s * t.sin(), 0.0],
            ]
        } else {
            // Cap: apex angle 160° + ε at (x, y) above the base (0,0)–(1,0).
            let eps: f64 = rng.gen_range(-1e-14..1e-14);
            let half = (180.0 - 160.0 - eps) / 2.0;
            let a: f64 = rng.gen_range(0.3..0.7);
            let (al, ar) = (half * a * 2.0, half * (1.0 - a) * 2.0);
            // Angles al, ar at the base corners; the apex from the law of sines.
            let (tl, tr) = (al.to_radians().tan(), ar.to_radians().tan());
            let x = tr / (tl + tr);
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [x, x * tl, 0.0]]
        };
        let q = random_rotation(&mut rng);
        tris.push(local.map(|v| {
            let r = rotate(q, v.map(|c| c * scale));
            [r[0] + offset[0], r[1] + offset[1], r[2] + offset[2]]
        }));
    }
    let positions: Vec<[f64; 3]> = tris.iter().flatten().copied().collect();
    let faces: Vec<[u32; 3]> = (0..tris.len() as u32)
        .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
        .collect();
    let cgal = face_predicates(&positions, &faces, ratio, cap_cos).expect("CGAL predicates");
    let th = FaceThresholds::new(ratio, cap_cos);
    let (mut disagree, mut fallbacks, mut naive_flips) = (0, 0, 0);
    let (mut needles, mut caps) = (0, 0);
    for (t, c) in tris.iter().zip(&cgal) {
        let (f, exact) = classify_face_counted(*t, &th);
        fallbacks += usize::from(exact);
        needles += usize::from(f.needle);
        caps += usize::from(f.cap);
        if (f.collinear, f.needle, f.cap) != (c.degenerate, c.needle, c.cap) {
            disagree += 1;
        }
        let (n, k) = naive(*t, ratio, cap_cos);
        if (n, k) != (c.needle, c.cap) {
            naive_flips += 1;
        }
    }
    println!(
        "{} borderline faces: {needles} needles, {caps} caps, {fallbacks} exact fallbacks, \
         {disagree} disagreements with CGAL; naive f64 formulas disagree on {naive_flips}",
        tris.len()
    );
    assert_eq!(disagree, 0);
    // The set really is borderline: both sides of each threshold occur, the filter has to give
    // up on many faces, and plain f64 gets some wrong.
    assert!(needles > 1000 && needles < 9000, "{needles}");
    assert!(caps > 1000 && caps < 9000, "{caps}");
    assert!(fallbacks > 1000, "{fallbacks}");
    assert!(naive_flips > 0, "naive f64 never flipped");
}
