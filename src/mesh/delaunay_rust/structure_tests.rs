//! Invariants of the triangulation checked after every insertion.

use super::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn check(tri: &Triangulation, inserted: &[u32]) -> Result<(), String> {
    for t in 0..tri.tets.len() {
        let v = tri.tets[t].v;
        if v == DEAD {
            continue;
        }
        if let Some(k) = v.iter().position(|&x| x == INFINITE) {
            for &x in inserted {
                let mut q = v.map(|y| if y == INFINITE { tri.p(x) } else { tri.p(y) });
                q[k] = tri.p(x);
                if orient(q[0], q[1], q[2], q[3]) > 0.0 {
                    return Err(format!("point {x} beyond hull facet of t{t} {v:?}"));
                }
            }
        }
        for i in 0..4 {
            let a = tri.tets[t].n[i];
            let (n, j) = ((a >> 2) as usize, (a & 3) as usize);
            if tri.tets[n].n[j] != (t * 4 + i) as u32 {
                return Err(format!(
                    "adj asym t{t} f{i} {v:?} -> n{n} f{j} {:?} whose back {} ; ntets {}",
                    tri.tets[n].v,
                    tri.tets[n].n[j],
                    tri.tets.len()
                ));
            }
            let mut f1: Vec<u32> = (0..4).filter(|&k| k != i).map(|k| v[k]).collect();
            let mut f2: Vec<u32> = (0..4)
                .filter(|&k| k != j)
                .map(|k| tri.tets[n].v[k])
                .collect();
            f1.sort();
            f2.sort();
            if f1 != f2 {
                return Err(format!(
                    "face mismatch t{t} f{i} {v:?} n{n} {:?}",
                    tri.tets[n].v
                ));
            }
        }
        if !v.contains(&INFINITE) {
            let q = v.map(|x| tri.p(x));
            if orient(q[0], q[1], q[2], q[3]) <= 0.0 {
                return Err(format!("bad orientation t{t}"));
            }
        }
    }
    Ok(())
}

#[test]
fn adjacency_orientation_and_hull_stay_valid_after_every_insertion() {
    use rand::Rng;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let points: Vec<[f64; 3]> = (0..1000)
        .map(|_| [rng.gen(), rng.gen(), rng.gen()])
        .collect();
    // Hilbert order: cavities then hold more tets than they have boundary faces at times,
    // which exercises the free list.
    let order: Vec<u32> = insertion_order(&points, &RustDelaunayOptions::default());
    let mut tri = Triangulation::new(&points, [order[0], order[1], order[2], order[3]], 100);
    check(&tri, &order[..4]).unwrap();
    let mut hint = 0;
    for (k, &pi) in order.iter().enumerate().skip(4) {
        hint = tri.insert(pi, hint).unwrap();
        if let Err(e) = check(&tri, &order[..=k]) {
            panic!("after inserting {pi}: {e}");
        }
    }
}
