//! Exact geometric predicates of the triangulation: floating-point determinants with Shewchuk's
//! static error bounds, falling back to the `robust` crate's adaptive exact arithmetic.

fn coord(p: &[f64; 3]) -> robust::Coord3D<f64> {
    robust::Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

/// Shewchuk's static error bound of the 3×3 orientation determinant, (7 + 56ε)ε with ε = 2⁻⁵³,
/// rounded up.
const ORIENT_BOUND: f64 = 7.771_561_172_376_1e-16;
/// Shewchuk's bound of the 4×4 lifted in-sphere determinant, (16 + 224ε)ε, rounded up by 1%
/// (the bound below is itself computed in floating point).
const INSPHERE_BOUND: f64 = 1.8e-15;

/// Sign of (b−a)·((c−a)×(d−a)), exact: positive for CGAL's positive orientation. A floating-point
/// evaluation with Shewchuk's forward error bound answers almost always; `robust` (adaptive
/// exact, whose `orient3d` has the opposite sign convention) decides the rest.
#[inline(always)]
pub(super) fn orient(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3], d: &[f64; 3]) -> f64 {
    let (bx, by, bz) = (b[0] - a[0], b[1] - a[1], b[2] - a[2]);
    let (cx, cy, cz) = (c[0] - a[0], c[1] - a[1], c[2] - a[2]);
    let (dx, dy, dz) = (d[0] - a[0], d[1] - a[1], d[2] - a[2]);
    let (cydz, czdy) = (cy * dz, cz * dy);
    let (czdx, cxdz) = (cz * dx, cx * dz);
    let (cxdy, cydx) = (cx * dy, cy * dx);
    let det = bx * (cydz - czdy) + by * (czdx - cxdz) + bz * (cxdy - cydx);
    let permanent = (cydz.abs() + czdy.abs()) * bx.abs()
        + (czdx.abs() + cxdz.abs()) * by.abs()
        + (cxdy.abs() + cydx.abs()) * bz.abs();
    if det.abs() > ORIENT_BOUND * permanent {
        return det;
    }
    -robust::orient3d(coord(a), coord(b), coord(c), coord(d))
}

/// Positive when `e` is strictly inside the circumsphere of the positively oriented (CGAL sense)
/// tet `a b c d`, exact. Filtered as [`orient`]; the permanent is bounded through the largest
/// coordinate differences. Shewchuk's `insphere` wants his positive orientation, so `a` and `b`
/// are swapped.
#[inline(always)]
pub(super) fn insphere(
    a: &[f64; 3],
    b: &[f64; 3],
    c: &[f64; 3],
    d: &[f64; 3],
    e: &[f64; 3],
) -> f64 {
    let (pa, pb) = (b, a);
    let (aex, aey, aez) = (pa[0] - e[0], pa[1] - e[1], pa[2] - e[2]);
    let (bex, bey, bez) = (pb[0] - e[0], pb[1] - e[1], pb[2] - e[2]);
    let (cex, cey, cez) = (c[0] - e[0], c[1] - e[1], c[2] - e[2]);
    let (dex, dey, dez) = (d[0] - e[0], d[1] - e[1], d[2] - e[2]);
    let ab = aex * bey - bex * aey;
    let bc = bex * cey - cex * bey;
    let cd = cex * dey - dex * cey;
    let da = dex * aey - aex * dey;
    let ac = aex * cey - cex * aey;
    let bd = bex * dey - dex * bey;
    let abc = aez * bc - bez * ac + cez * ab;
    let bcd = bez * cd - cez * bd + dez * bc;
    let cda = cez * da + dez * ac + aez * cd;
    let dab = dez * ab + aez * bd + bez * da;
    let alift = aex * aex + aey * aey + aez * aez;
    let blift = bex * bex + bey * bey + bez * bez;
    let clift = cex * cex + cey * cey + cez * cez;
    let dlift = dex * dex + dey * dey + dez * dez;
    let det = (dlift * abc - clift * dab) + (blift * cda - alift * bcd);
    // Each lift ≤ mx² + my² + mz² and each cofactor's permanent ≤ 6·mx·my·mz, so Shewchuk's
    // permanent is at most 24·(mx² + my² + mz²)·mx·my·mz.
    let mx = aex.abs().max(bex.abs()).max(cex.abs()).max(dex.abs());
    let my = aey.abs().max(bey.abs()).max(cey.abs()).max(dey.abs());
    let mz = aez.abs().max(bez.abs()).max(cez.abs()).max(dez.abs());
    let permanent = 24.0 * (mx * mx + my * my + mz * mz) * (mx * my * mz);
    if det.abs() > INSPHERE_BOUND * permanent {
        return det;
    }
    robust::insphere(coord(pa), coord(pb), coord(c), coord(d), coord(e))
}

/// Exact collinearity: the cross product's components are the three projected 2D orientations.
pub(super) fn collinear(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3]) -> bool {
    let proj = |p: &[f64; 3], i: usize, j: usize| robust::Coord { x: p[i], y: p[j] };
    [(0, 1), (1, 2), (0, 2)]
        .iter()
        .all(|&(i, j)| robust::orient2d(proj(a, i, j), proj(b, i, j), proj(c, i, j)) == 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orientation_and_insphere_signs_follow_cgal() {
        let a = [0.0, 0.0, 0.0];
        let b = [1.0, 0.0, 0.0];
        let c = [0.0, 1.0, 0.0];
        let d = [0.0, 0.0, 1.0];
        assert!(orient(&a, &b, &c, &d) > 0.0);
        assert!(orient(&b, &a, &c, &d) < 0.0);
        assert!(insphere(&a, &b, &c, &d, &[0.2, 0.2, 0.2]) > 0.0);
        assert!(insphere(&a, &b, &c, &d, &[2.0, 2.0, 2.0]) < 0.0);
        assert_eq!(insphere(&a, &b, &c, &d, &[1.0, 1.0, 0.0]), 0.0);
    }
}
