//! Our own 3D Delaunay tetrahedralization: incremental Bowyer–Watson insertion.
//!
//! - Insertion order: BRIO rounds (random halving), each round sorted along a 3D Hilbert curve, so
//!   consecutive points are close and the walk from the last new tet is short.
//! - Point location: visibility walk (exact `orient3d`) from the last created tet; a point equal to
//!   a vertex ends the walk at that vertex and is reported as a duplicate.
//! - Cavity: the connected set of tets whose circumsphere contains the point (exact `insphere`),
//!   re-filled by joining the point to the cavity's boundary faces (new tets are linked to each
//!   other through a small hash table of boundary edges); new tets reuse the cavity's slots.
//! - Predicates: floating-point determinants with Shewchuk's static error bounds, falling back to
//!   the `robust` crate's adaptive exact `orient3d`/`insphere`; coordinates are first scaled by a
//!   power of two (exact) so the degree-5 in-sphere determinant cannot overflow.
//! - An infinite vertex closes the triangulation over the convex hull, so hull growth is ordinary
//!   insertion; only finite tets are returned.
//! - Degeneracies (co-spherical, co-circular hull facets) are broken by the symbolic perturbation
//!   of Devillers & Teillaud ("Perturbations for Delaunay and weighted Delaunay 3D
//!   triangulations", 2011), which is also what CGAL's `Delaunay_triangulation_3` uses: points are
//!   ranked lexicographically (x, then y, then z) and a larger point is perturbed more. The
//!   perturbed triangulation is unique, so ours equals CGAL's even on grids.
//!
//! Cost (benches/delaunay.rs, 1M uniform points): 7.3 tets walked, 43 conflict tests and 27 tets
//! created per point; ordering is 6% of the time. The rest is cavity growth, bound by memory
//! latency (neighbour and mark loads of tets far apart in memory) more than by the predicates,
//! whose floating-point filters decide nearly every call.
//!
//! Storage is flat arrays with `u32` indices, no allocation per tet: per tet one 32-byte record of
//! its 4 vertices (numbered in insertion order, `INFINITE` for the infinite vertex) and its 4
//! neighbours packed as `tet * 4 + face`, where face `i` is the one opposite vertex `i`; a separate
//! array of per-insertion conflict marks; deleted slots go to a free list. The points are copied in
//! insertion order, so tets made close in time read points close in memory. Every tet is positively oriented (CGAL's sense); an infinite
//! tet is positive when a point beyond its hull facet, put in place of the infinite vertex, makes
//! it so.

mod order;
mod predicates;

use super::Tetrahedralization;
use crate::bridge::cgal::DuplicatePoint;
use crate::mesh::MeshError;
use order::insertion_order;
use predicates::{collinear, insphere, orient};
use std::time::Instant;

/// The infinite vertex, joined to every convex-hull facet.
const INFINITE: u32 = u32::MAX;

/// Vertices of a deleted tet slot (it also counts as infinite, so it is never output).
const DEAD: [u32; 4] = [INFINITE; 4];

/// Options of [`delaunay_rust`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RustDelaunayOptions {
    /// Seed of the BRIO shuffle. The triangulation does not depend on it (the perturbed Delaunay
    /// triangulation is unique), only the running time does. Default 0.
    pub seed: u64,
    /// Size at or below which the first BRIO round is not split further (points). Default 1000, in
    /// line with Amenta–Choi–Rote's BRIO where small first rounds only cost walking.
    pub brio_min_round: usize,
}

impl Default for RustDelaunayOptions {
    fn default() -> Self {
        Self {
            seed: 0,
            brio_min_round: 1000,
        }
    }
}

/// Where [`delaunay_rust_with_stats`] spent its time and how much work it did (for benchmarks).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RustDelaunayStats {
    /// Input checks and BRIO/Hilbert ordering (seconds).
    pub order_seconds: f64,
    /// Point location and cavity re-filling of all points (seconds).
    pub insert_seconds: f64,
    /// Collecting finite tets and duplicates (seconds).
    pub extract_seconds: f64,
    /// Tets visited by all walks.
    pub walk_steps: u64,
    /// Conflict (in-sphere / hull-side) tests run while growing cavities.
    pub conflict_tests: u64,
    /// Tets created (all cavities' boundary faces).
    pub tets_created: u64,
}

/// One face of the cavity's boundary: the new tet built on it and the outside neighbour it faces.
#[derive(Clone, Copy)]
struct BoundaryFace {
    /// The cavity tet's vertices with the one opposite the face replaced by the new point.
    verts: [u32; 4],
    /// Slot of the new point in `verts` (= the face index towards `outside`).
    face: u32,
    /// The outside tet and its face index, packed `tet * 4 + face`.
    outside: u32,
}

/// Where a point landed.
enum Located {
    /// A tet whose circumsphere (or, for an infinite tet, half-space) strictly contains the point.
    Conflict(u32),
    /// The point equals this vertex's point exactly.
    Duplicate(u32),
    /// No tet is in conflict: the structure is broken (a bug, reported as an error).
    Lost,
}

/// One tet: its vertices and, per face `i` (opposite `v[i]`), the neighbour packed
/// `tet * 4 + face`. Both in one 32-byte record, so a visit touches one cache line.
#[derive(Clone, Copy)]
#[repr(C, align(32))]
struct Tet {
    v: [u32; 4],
    n: [u32; 4],
}

/// The triangulation under construction and the scratch buffers its insertions reuse.
struct Triangulation<'a> {
    points: &'a [[f64; 3]],
    tets: Vec<Tet>,
    /// `stamp << 1 | in_conflict` for tets tested during the insertion numbered `stamp`.
    mark: Vec<u32>,
    stamp: u32,
    stack: Vec<u32>,
    cavity: Vec<u32>,
    /// Slots of deleted tets (vertices [`DEAD`]), reused first.
    free: Vec<u32>,
    boundary: Vec<BoundaryFace>,
    edge_keys: Vec<u64>,
    edge_vals: Vec<u32>,
    edge_stamp: Vec<u32>,
    /// Cheap xorshift state choosing the first face a walk step tests (randomized walks cannot
    /// cycle).
    walk_rng: u32,
    walk_steps: u64,
    conflict_tests: u64,
    tets_created: u64,
}

impl<'a> Triangulation<'a> {
    #[inline]
    fn p(&self, v: u32) -> &'a [f64; 3] {
        &self.points[v as usize]
    }

    fn new(points: &'a [[f64; 3]], simplex: [u32; 4], capacity: usize) -> Self {
        let mut t = Self {
            points,
            tets: Vec::with_capacity(capacity),
            mark: Vec::with_capacity(capacity),
            stamp: 0,
            stack: Vec::new(),
            cavity: Vec::new(),
            free: Vec::new(),
            boundary: Vec::new(),
            edge_keys: vec![0; 256],
            edge_vals: vec![0; 256],
            edge_stamp: vec![0; 256],
            walk_rng: 0x9e37_79b9,
            walk_steps: 0,
            conflict_tests: 0,
            tets_created: 0,
        };
        let [a, mut b, mut c, d] = simplex;
        if orient(t.p(a), t.p(b), t.p(c), t.p(d)) < 0.0 {
            std::mem::swap(&mut b, &mut c);
        }
        let finite = [a, b, c, d];
        t.tets.push(Tet {
            v: finite,
            n: [u32::MAX; 4],
        });
        for i in 0..4 {
            // Putting a point beyond face i in slot i flips the sign, so swap two other slots back.
            let mut v = finite;
            v[i] = INFINITE;
            v.swap((i + 1) % 4, (i + 2) % 4);
            t.tets.push(Tet {
                v,
                n: [u32::MAX; 4],
            });
        }
        t.mark = vec![0; 5];
        let face_key = |v: &[u32; 4], i: usize| {
            let mut f = [0u32; 3];
            let mut k = 0;
            for (j, &x) in v.iter().enumerate() {
                if j != i {
                    f[k] = x;
                    k += 1;
                }
            }
            f.sort_unstable();
            f
        };
        for s in 0..5 {
            for i in 0..4 {
                for u in 0..5 {
                    if u == s {
                        continue;
                    }
                    for j in 0..4 {
                        if face_key(&t.tets[s].v, i) == face_key(&t.tets[u].v, j) {
                            t.tets[s].n[i] = (u * 4 + j) as u32;
                        }
                    }
                }
            }
        }
        t
    }

    fn next_rand(&mut self) -> u32 {
        let mut x = self.walk_rng;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.walk_rng = x;
        x
    }

    /// Visibility walk from `start` towards `p`: cross a face while `p` is strictly beyond it.
    fn locate(&mut self, p: &[f64; 3], start: u32) -> Located {
        let mut t = start;
        if let Some(k) = self.tets[t as usize].v.iter().position(|&v| v == INFINITE) {
            t = self.tets[t as usize].n[k] >> 2;
        }
        let mut came_from = 4usize;
        let mut steps = 0usize;
        'walk: loop {
            let v = self.tets[t as usize].v;
            if v.contains(&INFINITE) {
                // Entered through its hull facet with p strictly beyond it.
                return Located::Conflict(t);
            }
            steps += 1;
            self.walk_steps += 1;
            if steps > self.tets.len() + 4 {
                return self.locate_brute_force(p);
            }
            let q = [self.p(v[0]), self.p(v[1]), self.p(v[2]), self.p(v[3])];
            let offset = self.next_rand() as usize;
            for k in 0..4 {
                let i = (k + offset) & 3;
                if i == came_from {
                    continue;
                }
                let mut r = q;
                r[i] = p;
                if orient(r[0], r[1], r[2], r[3]) < 0.0 {
                    let a = self.tets[t as usize].n[i];
                    t = a >> 2;
                    came_from = (a & 3) as usize;
                    continue 'walk;
                }
            }
            // p lies in the closed tet: at one of its vertices, or strictly inside its sphere.
            if let Some(k) = q.iter().position(|&x| x == p) {
                return Located::Duplicate(v[k]);
            }
            return Located::Conflict(t);
        }
    }

    /// Fallback if a walk ever runs longer than there are tets (it should not: walks in a
    /// Delaunay triangulation are acyclic).
    fn locate_brute_force(&self, p: &[f64; 3]) -> Located {
        for v in self.tets.iter().map(|t| &t.v) {
            for &x in v {
                if x != INFINITE && self.p(x) == p {
                    return Located::Duplicate(x);
                }
            }
        }
        match (0..self.tets.len() as u32)
            .find(|&t| self.tets[t as usize].v != DEAD && self.in_conflict(t, p))
        {
            Some(t) => Located::Conflict(t),
            None => Located::Lost,
        }
    }

    /// Whether `p` is in conflict with tet `t` under the symbolic perturbation: strictly inside
    /// its circumsphere (finite tet), or strictly beyond / on the perturbed circle of its hull
    /// facet (infinite tet).
    fn in_conflict(&self, t: u32, p: &[f64; 3]) -> bool {
        let v = self.tets[t as usize].v;
        if let Some(k) = v.iter().position(|&x| x == INFINITE) {
            let mut q = [p; 4];
            for (j, &x) in v.iter().enumerate() {
                if j != k {
                    q[j] = self.p(x);
                }
            }
            let o = orient(q[0], q[1], q[2], q[3]);
            if o != 0.0 {
                return o > 0.0;
            }
            // p is in the facet's plane: inside its circumcircle iff inside the sphere of the
            // finite tet behind the facet (any sphere through the facet cuts the plane in it).
            let behind = self.tets[t as usize].n[k];
            let n = self.tets[(behind >> 2) as usize].v;
            let s = insphere(self.p(n[0]), self.p(n[1]), self.p(n[2]), self.p(n[3]), p);
            if s != 0.0 {
                return s > 0.0;
            }
            let apex = self.p(n[(behind & 3) as usize]);
            let mut facet = [0u32; 3];
            let mut m = 0;
            for &x in &v {
                if x != INFINITE {
                    facet[m] = x;
                    m += 1;
                }
            }
            self.coplanar_perturbed(facet, p, apex)
        } else {
            let q = [self.p(v[0]), self.p(v[1]), self.p(v[2]), self.p(v[3])];
            let s = insphere(q[0], q[1], q[2], q[3], p);
            if s != 0.0 {
                return s > 0.0;
            }
            self.spherical_perturbed(v, p)
        }
    }

    /// Perturbed in-sphere for `p` exactly on the sphere of the finite tet `v`: the largest point
    /// (lexicographically) decides; if it is `p`, p is outside; if it is a vertex, p is inside iff
    /// p replacing it keeps the tet's orientation (a zero passes to the next largest).
    fn spherical_perturbed(&self, v: [u32; 4], p: &[f64; 3]) -> bool {
        let mut ranked: [(&[f64; 3], usize); 5] = [
            (self.p(v[0]), 0),
            (self.p(v[1]), 1),
            (self.p(v[2]), 2),
            (self.p(v[3]), 3),
            (p, 4),
        ];
        ranked.sort_unstable_by(|a, b| b.0.partial_cmp(a.0).unwrap_or(std::cmp::Ordering::Equal));
        let q = v.map(|x| self.p(x));
        for &(_, slot) in &ranked {
            if slot == 4 {
                return false;
            }
            let mut r = q;
            r[slot] = p;
            let o = orient(r[0], r[1], r[2], r[3]);
            if o != 0.0 {
                return o > 0.0;
            }
        }
        false
    }

    /// Perturbed in-circle for `p` exactly on the circumcircle of hull facet `facet` (coplanar):
    /// as above in the plane, with "keeps the orientation" read as "lies on the same side of the
    /// opposite edge", tested against an `apex` off the plane.
    fn coplanar_perturbed(&self, facet: [u32; 3], p: &[f64; 3], apex: &[f64; 3]) -> bool {
        let q = facet.map(|x| self.p(x));
        let mut ranked: [(&[f64; 3], usize); 4] = [(q[0], 0), (q[1], 1), (q[2], 2), (p, 3)];
        ranked.sort_unstable_by(|a, b| b.0.partial_cmp(a.0).unwrap_or(std::cmp::Ordering::Equal));
        for &(_, slot) in &ranked {
            if slot == 3 {
                return false;
            }
            let (y, z) = (q[(slot + 1) % 3], q[(slot + 2) % 3]);
            let side_p = orient(y, z, p, apex);
            if side_p != 0.0 {
                let side_v = orient(y, z, q[slot], apex);
                return (side_p > 0.0) == (side_v > 0.0);
            }
        }
        false
    }

    /// Inserts point `pi` starting the walk at `hint`; returns a new tet (the next hint) or the
    /// vertex `pi` duplicates (`Err(Some(v))`), `Err(None)` if no tet could be found.
    fn insert(&mut self, pi: u32, hint: u32) -> Result<u32, Option<u32>> {
        let p = self.p(pi);
        let t0 = match self.locate(p, hint) {
            Located::Duplicate(v) => return Err(Some(v)),
            Located::Lost => return Err(None),
            Located::Conflict(t) => t,
        };
        self.stamp += 1;
        let s = self.stamp << 1;
        self.stack.clear();
        self.cavity.clear();
        self.boundary.clear();
        self.mark[t0 as usize] = s | 1;
        self.stack.push(t0);
        self.cavity.push(t0);
        while let Some(c) = self.stack.pop() {
            for i in 0..4 {
                let a = self.tets[c as usize].n[i];
                let n = a >> 2;
                let m = self.mark[n as usize];
                let inside = if m >> 1 == self.stamp {
                    m & 1 == 1
                } else {
                    let r = self.in_conflict(n, p);
                    self.conflict_tests += 1;
                    self.mark[n as usize] = s | u32::from(r);
                    if r {
                        self.stack.push(n);
                        self.cavity.push(n);
                    }
                    r
                };
                if !inside {
                    let mut verts = self.tets[c as usize].v;
                    verts[i] = pi;
                    self.boundary.push(BoundaryFace {
                        verts,
                        face: i as u32,
                        outside: a,
                    });
                }
            }
        }

        let num_new = self.boundary.len();
        self.tets_created += num_new as u64;
        let table_len = (4 * num_new).next_power_of_two().max(256);
        if self.edge_keys.len() < table_len {
            self.edge_keys = vec![0; table_len];
            self.edge_vals = vec![0; table_len];
            self.edge_stamp = vec![0; table_len];
        }
        let mask = self.edge_keys.len() - 1;
        let shift = 64 - self.edge_keys.len().trailing_zeros();
        let mut first_new = 0;
        for k in 0..num_new {
            let b = self.boundary[k];
            let t = if k < self.cavity.len() {
                self.cavity[k]
            } else if let Some(f) = self.free.pop() {
                f
            } else {
                self.tets.push(Tet {
                    v: [0; 4],
                    n: [0; 4],
                });
                self.mark.push(0);
                (self.tets.len() - 1) as u32
            };
            if k == 0 {
                first_new = t;
            }
            let (tu, i) = (t as usize, b.face as usize);
            self.tets[tu].v = b.verts;
            self.tets[tu].n[i] = b.outside;
            self.tets[(b.outside >> 2) as usize].n[(b.outside & 3) as usize] = t * 4 + b.face;
            for j in 0..4 {
                if j == i {
                    continue;
                }
                // Face j holds p and the edge of the two slots other than i and j; the new tet on
                // the other boundary face through that edge is its neighbour.
                let (mut e0, mut e1) = (u32::MAX, u32::MAX);
                for (slot, &x) in b.verts.iter().enumerate() {
                    if slot != i && slot != j {
                        if e0 == u32::MAX {
                            e0 = x;
                        } else {
                            e1 = x;
                        }
                    }
                }
                let key = (u64::from(e0.min(e1)) << 32) | u64::from(e0.max(e1));
                let mut h = (key.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> shift) as usize;
                loop {
                    if self.edge_stamp[h] != self.stamp {
                        self.edge_stamp[h] = self.stamp;
                        self.edge_keys[h] = key;
                        self.edge_vals[h] = t * 4 + j as u32;
                        break;
                    }
                    if self.edge_keys[h] == key {
                        let other = self.edge_vals[h];
                        self.tets[tu].n[j] = other;
                        self.tets[(other >> 2) as usize].n[(other & 3) as usize] = t * 4 + j as u32;
                        // Each edge is on exactly two boundary faces: free the slot's key.
                        self.edge_keys[h] = u64::MAX;
                        break;
                    }
                    h = (h + 1) & mask;
                }
            }
        }
        // A cavity can hold more tets than its boundary has faces: park the spare slots.
        for k in num_new..self.cavity.len() {
            let t = self.cavity[k];
            self.tets[t as usize].v = DEAD;
            self.free.push(t);
        }
        Ok(first_new)
    }
}

/// Checks that the points can be indexed with `u32` (one value is the infinite vertex) and are
/// finite.
pub(crate) fn check_points(points: &[[f64; 3]]) -> Result<(), MeshError> {
    if points.len() >= INFINITE as usize {
        return Err(MeshError::Input(format!(
            "Delaunay: {} points, more than u32 indices allow",
            points.len()
        )));
    }
    if let Some((i, p)) = points
        .iter()
        .enumerate()
        .find(|(_, p)| !p.iter().all(|c| c.is_finite()))
    {
        return Err(MeshError::Input(format!(
            "Delaunay: point {i} has a non-finite coordinate {p:?}"
        )));
    }
    Ok(())
}

/// 2^-e with 2^(e-1) ≤ max |coordinate| < 2^e (1 for all-zero input).
fn power_of_two_scale(points: &[[f64; 3]]) -> f64 {
    let max = points
        .iter()
        .flat_map(|p| p.iter())
        .fold(0.0f64, |m, c| m.max(c.abs()));
    if max == 0.0 {
        return 1.0;
    }
    // Exponent from the bits (exact; subnormal maxima just get the smallest normal exponent).
    let biased = ((max.to_bits() >> 52) & 0x7ff) as i32;
    let e = biased.max(1) - 1022; // max in [2^(e-1), 2^e)
                                  // Two factors keep each intermediate power in range at both ends of the exponent range.
    let half = -e / 2;
    f64::powi(2.0, half) * f64::powi(2.0, -e - half)
}

/// The first 4 affinely independent points in `order` (positions in `order`), or the dimension
/// the points span.
fn initial_simplex(points: &[[f64; 3]], order: &[u32]) -> Result<[usize; 4], i32> {
    let p = |k: usize| &points[order[k] as usize];
    if order.is_empty() {
        return Err(-1);
    }
    let b = (1..order.len()).find(|&k| p(k) != p(0)).ok_or(0)?;
    let c = (b + 1..order.len())
        .find(|&k| !collinear(p(0), p(b), p(k)))
        .ok_or(1)?;
    let d = (c + 1..order.len())
        .find(|&k| orient(p(0), p(b), p(c), p(k)) != 0.0)
        .ok_or(2)?;
    Ok([0, b, c, d])
}

/// Delaunay tetrahedralization of `points` (finite tets, positively oriented, input indices; exact
/// copies reported as duplicates of the smallest equal index). Errors: non-finite coordinates, too
/// many points, fewer than 4 distinct points or all coplanar.
pub fn delaunay_rust(
    points: &[[f64; 3]],
    options: &RustDelaunayOptions,
) -> Result<Tetrahedralization, MeshError> {
    delaunay_rust_with_stats(points, options).map(|(t, _)| t)
}

/// [`delaunay_rust`] with timings and work counts.
pub fn delaunay_rust_with_stats(
    points: &[[f64; 3]],
    options: &RustDelaunayOptions,
) -> Result<(Tetrahedralization, RustDelaunayStats), MeshError> {
    let clock = Instant::now();
    check_points(points)?;
    // Points are scaled by a power of two (exact, so every predicate keeps its sign) to a largest
    // magnitude in [0.5, 1): the in-sphere determinant is of degree 5 and would overflow or
    // underflow for coordinates beyond about 1e±60.
    let scale = power_of_two_scale(points);
    let scaled: std::borrow::Cow<[[f64; 3]]> = if scale == 1.0 {
        std::borrow::Cow::Borrowed(points)
    } else {
        std::borrow::Cow::Owned(points.iter().map(|p| p.map(|c| c * scale)).collect())
    };
    let mut order = insertion_order(&scaled, options);
    let simplex = initial_simplex(&scaled, &order).map_err(|dimension| {
        let shape = match dimension {
            -1 => "no points",
            0 => "a single distinct point",
            1 => "collinear points",
            _ => "coplanar points",
        };
        MeshError::Input(format!(
            "Delaunay: {} input points span only dimension {dimension} ({shape}); a 3D \
             triangulation needs 4 points not in one plane",
            points.len()
        ))
    })?;
    // Move the simplex to the front, keeping the others in sorted order.
    let first: Vec<u32> = simplex.iter().map(|&k| order[k]).collect();
    for &k in simplex.iter().rev() {
        order.remove(k);
    }
    order.splice(0..0, first);
    // Vertices are numbered in insertion order (and their points copied so), so that tets made
    // close in time touch points close in memory; `order` maps them back to input indices.
    let sorted: Vec<[f64; 3]> = order.iter().map(|&i| scaled[i as usize]).collect();
    drop(scaled);
    // Random points have about 6.7 tets per point; the packed neighbour index needs tet < 2^30.
    let mut tri = Triangulation::new(&sorted, [0, 1, 2, 3], 7 * points.len() + 16);
    let order_seconds = clock.elapsed().as_secs_f64();
    let clock = Instant::now();
    // (input index of the copy, vertex it equals)
    let mut duplicate_of: Vec<(u32, u32)> = Vec::new();
    let mut hint = 0u32;
    for v in 4..sorted.len() as u32 {
        match tri.insert(v, hint) {
            Ok(t) => hint = t,
            Err(Some(kept)) => duplicate_of.push((order[v as usize], kept)),
            Err(None) => {
                return Err(MeshError::Input(format!(
                    "Delaunay: internal error, no tet found for point {}",
                    order[v as usize]
                )))
            }
        }
        if tri.tets.len() >= 1 << 30 {
            return Err(MeshError::Input(format!(
                "Delaunay: {} points need more than 2^30 tets",
                points.len()
            )));
        }
    }

    let insert_seconds = clock.elapsed().as_secs_f64();
    let clock = Instant::now();
    // Kept = smallest input index among equal points: a vertex takes a smaller copy's index.
    let mut input_of = order;
    let mut duplicates = Vec::with_capacity(duplicate_of.len());
    duplicate_of.sort_unstable_by_key(|&(index, v)| (v, index));
    for group in duplicate_of.chunk_by(|a, b| a.1 == b.1) {
        let vertex = group[0].1 as usize;
        let kept = input_of[vertex].min(group[0].0);
        if kept != input_of[vertex] {
            duplicates.push(DuplicatePoint {
                index: input_of[vertex],
                kept,
            });
            input_of[vertex] = kept;
        }
        for &(index, _) in group {
            if index != kept {
                duplicates.push(DuplicatePoint { index, kept });
            }
        }
    }
    duplicates.sort_unstable();
    let tets: Vec<[u32; 4]> = tri
        .tets
        .iter()
        .map(|t| &t.v)
        .filter(|v| !v.contains(&INFINITE))
        .map(|v| v.map(|x| input_of[x as usize]))
        .collect();
    let stats = RustDelaunayStats {
        order_seconds,
        insert_seconds,
        extract_seconds: clock.elapsed().as_secs_f64(),
        walk_steps: tri.walk_steps,
        conflict_tests: tri.conflict_tests,
        tets_created: tri.tets_created,
    };
    Ok((Tetrahedralization { tets, duplicates }, stats))
}

#[cfg(test)]
mod structure_tests;
