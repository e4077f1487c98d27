use super::*;
use crate::train::params::ParamArrays;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// `n` Gaussians; `opacities[i]` gives Gaussian `i`'s opacity; every other parameter is
/// distinct per Gaussian so copies can be traced.
fn scene(opacities: &[f64]) -> SceneArrays {
    let n = opacities.len();
    let mut s = SceneArrays {
        means: Vec::new(),
        log_scales: Vec::new(),
        quats: Vec::new(),
        opacity_logits: opacities.iter().map(|&o| logit(o) as f32).collect(),
        sh: Vec::new(),
    };
    for i in 0..n {
        let t = i as f32;
        s.means.extend([t, 2.0 * t, -t]);
        s.log_scales.extend([-2.0 - 0.1 * t, -2.5, -3.0 + 0.05 * t]);
        s.quats.extend([1.0, 0.1 * t, -0.2, 0.05 * t]);
        s.sh.extend((0..SH_STRIDE).map(|k| t + 0.01 * k as f32));
    }
    s
}

fn row(values: &[f32], stride: usize, i: usize) -> &[f32] {
    &values[i * stride..(i + 1) * stride]
}

#[test]
fn binomials_and_relocation_formula_on_hand_values() {
    let b = Binomials::new(51);
    assert_eq!(b.get(4, 2), 6.0);
    assert_eq!(b.get(50, 25), 126_410_606_437_752.0);
    // n = 1 leaves the Gaussian unchanged.
    let (o, s) = relocation_update(0.3, [1.0, 2.0, 3.0], 1, &b);
    assert!((o - 0.3).abs() < 1e-15);
    assert!((s[1] - 2.0).abs() < 1e-14);
    // n = 2, o = 0.75: o' = 1 − √0.25 = 0.5, D = 2·0.5 − 0.5²/√2, s' = 0.75/D · s.
    let (o, s) = relocation_update(0.75, [1.0, 1.0, 2.0], 2, &b);
    assert!((o - 0.5).abs() < 1e-15);
    let expected = 0.75 / (1.0 - 0.25 / 2f64.sqrt());
    assert!((s[0] - expected).abs() < 1e-14 && (s[2] - 2.0 * expected).abs() < 1e-14);
    assert!((expected - 0.911_052_925_390_944_6).abs() < 1e-15);
    // A vanishing opacity splits without NaN: o' ≈ o/n, D ≈ n·o', so the scale is kept.
    let (o, s) = relocation_update(1e-44, [1.0; 3], 4, &b);
    assert!((o / 2.5e-45 - 1.0).abs() < 1e-12);
    assert!((s[0] - 1.0).abs() < 1e-12);
    let (o, s) = relocation_update(0.0, [1.0; 3], 4, &b);
    assert_eq!((o, s), (0.0, [1.0; 3]));
    // The defining property: n coincident copies composite to the same 1D opacity integral.
    for (opacity, n) in [(0.9, 3), (0.4, 5), (0.05, 12), (0.99, 40)] {
        let sigma = 0.7;
        let (o_new, s_new) = relocation_update(opacity, [sigma; 3], n, &b);
        let s_new = s_new[0];
        let (steps, half) = (20_000, 12.0 * sigma);
        let dx = 2.0 * half / steps as f64;
        let integral: f64 = (0..=steps)
            .map(|j| {
                let x = -half + j as f64 * dx;
                let g = (-0.5 * x * x / (s_new * s_new)).exp();
                let w = if j == 0 || j == steps { 0.5 } else { 1.0 };
                w * (1.0 - (1.0 - o_new * g).powi(n as i32))
            })
            .sum::<f64>()
            * dx;
        let target = opacity * sigma * (2.0 * std::f64::consts::PI).sqrt();
        assert!(
            (integral - target).abs() < 1e-6 * target,
            "o {opacity} n {n}: {integral} vs {target}"
        );
        assert!((1.0 - (1.0 - o_new).powi(n as i32) - opacity).abs() < 1e-12);
    }
}

/// Runs `f` on `s` as a parameter table (the five Gaussian groups).
fn on_table<T>(s: &mut SceneArrays, f: impl FnOnce(&mut ParamArrays) -> T) -> T {
    let mut table = ParamArrays::from_scene(std::mem::take(s));
    let out = f(&mut table);
    *s = table.to_scene();
    out
}

/// A group beyond the five follows relocation and growth by its rule alone: `Copy` rows are
/// their source's, `Reset` rows take the value; moments of both are zeroed and grown.
#[test]
fn extra_groups_follow_relocation_and_growth_by_their_rule() {
    use crate::train::params::{LrRule, ParamGroup, Relocation};
    let opacities = [0.9, 0.001, 0.5, 0.0001, 0.3, 0.002, 0.7, 0.8];
    let n = opacities.len();
    let mut table = ParamArrays::from_scene(scene(&opacities));
    let copy = ParamGroup {
        name: "dummy_copy",
        stride: 2,
        lr: LrRule::Constant(0.1),
        relocation: Relocation::Copy,
    };
    let reset = ParamGroup {
        name: "dummy_reset",
        stride: 9,
        relocation: Relocation::Reset(-1.0),
        ..copy
    };
    table.push(copy, (0..2 * n).map(|i| i as f32).collect());
    table.push(reset, (0..9 * n).map(|i| i as f32).collect());
    let mut moments = table.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let options = McmcOptions {
        grow_rate: 0.5,
        ..Default::default()
    };
    let report = refine(&mut table, &options, &mut rng).unwrap();
    reset_moments(&mut moments, &report).unwrap();
    let grown = report.num_gaussians();
    assert!(grown > n && !report.relocations.is_empty());
    assert_eq!(table.check().unwrap(), grown);
    assert_eq!(moments.check().unwrap(), grown);
    let (c, r) = (&table.values[5], &table.values[6]);
    for &(target, source) in &report.relocations {
        assert_eq!(
            c[2 * target..2 * target + 2],
            [2 * source, 2 * source + 1].map(|v| v as f32)
        );
        assert!(r[9 * target..9 * target + 9].iter().all(|&v| v == -1.0));
    }
    for i in report.added.clone() {
        assert!(r[9 * i..9 * i + 9].iter().all(|&v| v == -1.0));
        let row = &c[2 * i..2 * i + 2];
        assert!((0..n).any(|j| row == [2 * j, 2 * j + 1].map(|v| v as f32)));
    }
    for i in report.moments_to_reset() {
        assert!(moments.values[5][2 * i..2 * i + 2]
            .iter()
            .all(|&v| v == 0.0));
        assert!(moments.values[6][9 * i..9 * i + 9]
            .iter()
            .all(|&v| v == 0.0));
    }
}

#[test]
fn relocation_revives_the_dead_onto_their_sources() {
    let opacities = [0.9, 0.001, 0.5, 0.0001, 0.3, 0.002, 0.7, 0.8];
    let before = scene(&opacities);
    let mut s = before.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let options = McmcOptions::default();
    let mut report = RefineReport::default();
    on_table(&mut s, |p| {
        relocate_dead(p, &options, &mut rng, &mut report)
    })
    .unwrap();
    assert_eq!(check_scene(&s).unwrap(), opacities.len());
    let dead = [1, 3, 5];
    assert_eq!(
        report.relocations.iter().map(|r| r.0).collect::<Vec<_>>(),
        dead
    );
    let b = Binomials::new(options.max_ratio);
    for &(target, source) in &report.relocations {
        assert!(!dead.contains(&source), "source {source} is dead");
        // The target is a copy of the (updated) source, position and all.
        assert_eq!(row(&s.means, 3, target), row(&before.means, 3, source));
        assert_eq!(row(&s.quats, 4, target), row(&before.quats, 4, source));
        assert_eq!(
            row(&s.sh, SH_STRIDE, target),
            row(&before.sh, SH_STRIDE, source)
        );
        assert_eq!(row(&s.log_scales, 3, target), row(&s.log_scales, 3, source));
        assert_eq!(s.opacity_logits[target], s.opacity_logits[source]);
        assert!(sigmoid(s.opacity_logits[target] as f64) > options.min_opacity);
    }
    for &source in &report.relocation_sources {
        let copies = report.relocations.iter().filter(|r| r.1 == source).count();
        let o = sigmoid(before.opacity_logits[source] as f64);
        let ls = row(&before.log_scales, 3, source);
        let scales = [ls[0], ls[1], ls[2]].map(|v| (v as f64).exp());
        let (o_new, s_new) = relocation_update(o, scales, copies + 1, &b);
        let got_o = sigmoid(s.opacity_logits[source] as f64);
        assert!((got_o - o_new).abs() < 1e-6, "{got_o} vs {o_new}");
        let got_s = (s.log_scales[source * 3] as f64).exp();
        assert!((got_s - s_new[0]).abs() < 1e-6 * s_new[0]);
    }
    // Gaussians that were neither dead nor sampled are untouched.
    for i in 0..opacities.len() {
        if !dead.contains(&i) && !report.relocation_sources.contains(&i) {
            assert_eq!(s.opacity_logits[i], before.opacity_logits[i]);
            assert_eq!(row(&s.log_scales, 3, i), row(&before.log_scales, 3, i));
        }
    }
    let mut reset = report.moments_to_reset();
    assert!(dead.iter().all(|d| reset.contains(d)));
    reset.retain(|i| !dead.contains(i));
    assert_eq!(reset, report.relocation_sources);
}

#[test]
fn growth_respects_the_cap_and_is_deterministic_per_seed() {
    let opacities: Vec<f64> = (0..100).map(|i| 0.01 + 0.009 * i as f64).collect();
    let options = McmcOptions {
        cap_max: 112,
        ..Default::default()
    };
    let run = |seed: u64| {
        let mut s = scene(&opacities);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut counts = Vec::new();
        for _ in 0..4 {
            let report = on_table(&mut s, |p| refine(p, &options, &mut rng)).unwrap();
            counts.push(report.num_gaussians());
            assert_eq!(check_scene(&s).unwrap(), report.num_gaussians());
            for i in report.added.clone() {
                // Each new Gaussian is a copy of some existing one (its mean is one of the
                // originals': noise was not injected here).
                let m = row(&s.means, 3, i);
                assert!((0..100).any(|j| row(&s.means, 3, j) == m));
            }
        }
        (s, counts)
    };
    let (a, counts) = run(11);
    // 100 → 105 → 110 → 112 (cap) → 112.
    assert_eq!(counts, vec![105, 110, 112, 112]);
    let (b, _) = run(11);
    assert_eq!(a, b);
    let (c, _) = run(12);
    assert_ne!(a, c);

    let mut moments = scene(&opacities);
    let mut s = scene(&opacities);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let report = on_table(&mut s, |p| refine(p, &options, &mut rng)).unwrap();
    on_table(&mut moments, |m| reset_moments(m, &report)).unwrap();
    assert_eq!(check_scene(&moments).unwrap(), 105);
    assert!(moments.sh[100 * SH_STRIDE..].iter().all(|&v| v == 0.0));
}

#[test]
fn refine_schedule_matches_gsplat() {
    let o = McmcOptions::default();
    assert!(!should_refine(500, &o));
    assert!(should_refine(600, &o));
    assert!(!should_refine(650, &o));
    assert!(should_refine(24_900, &o));
    assert!(!should_refine(25_000, &o));
}

#[test]
fn position_noise_has_the_gated_covariance() {
    // 4000 copies of one low-opacity Gaussian, plus one opaque Gaussian that must not move.
    let n = 4000;
    let mut opacities = vec![0.001; n];
    opacities.push(0.9);
    let mut s = scene(&opacities);
    let q = unit_quat();
    for i in 0..=n {
        s.means[3 * i..3 * i + 3].fill(0.0);
        s.log_scales[3 * i..3 * i + 3].copy_from_slice(&[-1.0, -1.5, -2.0]);
        s.quats[4 * i..4 * i + 4].copy_from_slice(&q);
    }
    let options = McmcOptions::default();
    let lr = 1.6e-6;
    let draw = NoiseDraw {
        seed: 5,
        step: 1,
        lr_means: lr,
    };
    inject_position_noise(&mut s, draw, &options).unwrap();
    // Gate σ(−100·0.895) ≈ 1e-39: the opaque one moves by less than f32 can tell from 0.
    assert!(s.means[3 * n..].iter().all(|v| v.abs() < 1e-30));
    let cov = covariance(&s, 0).unwrap();
    let gate = sigmoid(-100.0 * (0.001 - 0.005));
    let c = lr * 5e5 * gate;
    let expected = cov * cov * (c * c);
    let mut empirical = Matrix3::zeros();
    for i in 0..n {
        let m = Vector3::new(s.means[3 * i], s.means[3 * i + 1], s.means[3 * i + 2]).cast::<f64>();
        empirical += m * m.transpose() / n as f64;
    }
    let rel = (empirical - expected).norm() / expected.norm();
    assert!(rel < 0.08, "empirical {empirical} vs {expected} ({rel})");
}

fn unit_quat() -> [f32; 4] {
    let n = (1.0f32 + 0.09 + 0.04 + 0.01).sqrt();
    [1.0 / n, 0.3 / n, -0.2 / n, 0.1 / n]
}

#[test]
fn regularizer_gradients_match_finite_differences() {
    let opacities = [0.2, 0.7, 0.01];
    let s = scene(&opacities);
    let mut grads = scene(&opacities);
    for v in [
        &mut grads.means,
        &mut grads.log_scales,
        &mut grads.quats,
        &mut grads.opacity_logits,
        &mut grads.sh,
    ] {
        v.fill(0.5);
    }
    let options = McmcOptions::default();
    let loss = add_regularizer_grads(&s, &mut grads, &options).unwrap();
    // f64 evaluation of the same loss for finite differences.
    let f = |logits: &[f64], log_scales: &[f64]| {
        0.01 * logits.iter().map(|&l| sigmoid(l)).sum::<f64>() / 3.0
            + 0.01 * log_scales.iter().map(|&v| v.exp()).sum::<f64>() / 9.0
    };
    let logits: Vec<f64> = s.opacity_logits.iter().map(|&v| v as f64).collect();
    let ls: Vec<f64> = s.log_scales.iter().map(|&v| v as f64).collect();
    assert!((loss - f(&logits, &ls)).abs() < 1e-12);
    let h = 1e-6;
    for i in 0..3 {
        let (mut p, mut m) = (logits.clone(), logits.clone());
        p[i] += h;
        m[i] -= h;
        let fd = (f(&p, &ls) - f(&m, &ls)) / (2.0 * h);
        assert!(
            (grads.opacity_logits[i] as f64 - 0.5 - fd).abs() < 1e-7,
            "{fd}"
        );
    }
    for j in 0..9 {
        let (mut p, mut m) = (ls.clone(), ls.clone());
        p[j] += h;
        m[j] -= h;
        let fd = (f(&logits, &p) - f(&logits, &m)) / (2.0 * h);
        assert!((grads.log_scales[j] as f64 - 0.5 - fd).abs() < 1e-7, "{fd}");
    }
    assert!(grads.means.iter().all(|&v| v == 0.5));
    let short = SceneArrays::default();
    assert!(add_regularizer_grads(&s, &mut short.clone(), &options).is_err());
}
