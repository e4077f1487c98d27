use super::*;
use rand::{Rng, RngCore, SeedableRng};

fn checkpoint() -> (Checkpoint, ChaCha8Rng) {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let n = 7;
    let arrays = |rng: &mut ChaCha8Rng| SceneArrays {
        means: (0..3 * n).map(|_| rng.gen_range(-1.0..1.0)).collect(),
        log_scales: (0..3 * n).map(|_| rng.gen_range(-5.0..0.0)).collect(),
        quats: (0..4 * n).map(|_| rng.gen()).collect(),
        opacity_logits: (0..n).map(|_| rng.gen_range(-3.0..3.0)).collect(),
        sh: (0..SH_STRIDE * n).map(|_| rng.gen()).collect(),
    };
    let scene = arrays(&mut rng);
    let m = arrays(&mut rng);
    let mut v = arrays(&mut rng);
    // NaN payloads and signed zeros survive.
    v.sh[3] = f32::from_bits(0x7fc0_1234);
    v.sh[4] = -0.0;
    let poses: Vec<Isometry3<f64>> = (0..4)
        .map(|j| {
            Isometry3::new(
                Vector3::new(j as f64, 0.5, -1.0 / 3.0),
                Vector3::new(0.1, -0.2 * j as f64, 0.3),
            )
        })
        .collect();
    let mut pose_adam = VecAdam::<6>::new(4, AdamParams::default());
    pose_adam.begin_step();
    pose_adam.direction(2, &[0.1, -0.2, 0.3, 1e-9, 0.0, 5.0]);
    let mut point_adam = VecAdam::<3>::new(5, AdamParams::default());
    point_adam.begin_step();
    point_adam.direction(4, &[1.0, 2.0, std::f64::consts::PI]);
    // Leave the RNG mid-block (an odd number of u32 words).
    for _ in 0..3 {
        rng.next_u32();
    }
    let checkpoint = Checkpoint {
        step: 1234,
        options_hash: options_hash(b"{\"lr\":1e-5}"),
        sh_degree: 3,
        scene,
        scene_adam: SceneAdamState { step: 1234, m, v },
        image_ids: [3, 1, 7, 9].map(ImageId).to_vec(),
        cam_from_world: poses,
        pose_adam: VecAdamState::capture(&pose_adam),
        pose_frozen: vec![true, false, false, true],
        point_ids: [10, 11, 12, 13, u64::MAX - 1].map(Point3DId).to_vec(),
        points_world: (0..5)
            .map(|k| Vector3::new(k as f64 / 7.0, -1e-300, 1e300))
            .collect(),
        point_adam: VecAdamState::capture(&point_adam),
        rng: RngState::capture(&rng),
    };
    (checkpoint, rng)
}

fn bits(c: &Checkpoint) -> Vec<u8> {
    c.to_bytes().unwrap()
}

#[test]
fn round_trip_is_bit_identical_and_the_rng_continues() {
    let (original, mut rng) = checkpoint();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("step_1234.ckpt");
    save(&path, &original).unwrap();
    let loaded = load(&path).unwrap();
    // PartialEq on f32 would fail on the NaN; compare bytes and the NaN's bits.
    assert_eq!(bits(&loaded), bits(&original));
    assert_eq!(loaded.scene_adam.v.sh[3].to_bits(), 0x7fc0_1234);
    assert_eq!(loaded.cam_from_world, original.cam_from_world);
    assert_eq!(loaded.points_world, original.points_world);
    assert_eq!(loaded.pose_adam, original.pose_adam);
    assert_eq!(loaded.point_ids, original.point_ids);
    assert_eq!(loaded.rng, original.rng);
    let mut restored = loaded.rng.restore();
    let expected: Vec<u64> = (0..10).map(|_| rng.next_u64()).collect();
    let got: Vec<u64> = (0..10).map(|_| restored.next_u64()).collect();
    assert_eq!(got, expected);
    assert!(loaded.check_options(original.options_hash).is_ok());
    assert!(matches!(
        loaded.check_options(options_hash(b"{}")),
        Err(CheckpointErrorKind::OptionsMismatch { .. })
    ));
    // No temp file is left beside it.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn truncated_and_foreign_files_are_clear_errors() {
    let (original, _) = checkpoint();
    let bytes = bits(&original);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.ckpt");
    // Every truncation point is an error naming a section, never a panic.
    for cut in (0..bytes.len()).step_by(97).chain([bytes.len() - 1]) {
        std::fs::write(&path, &bytes[..cut]).unwrap();
        let err = load(&path).unwrap_err();
        assert!(
            matches!(err.kind, CheckpointErrorKind::Truncated { .. }),
            "cut at {cut}: {err}"
        );
    }
    std::fs::write(&path, &bytes[..bytes.len() - 5]).unwrap();
    let message = load(&path).unwrap_err().to_string();
    assert!(message.contains("bad.ckpt") && message.contains("point Adam second moments"));
    let mut extra = bytes.clone();
    extra.push(0);
    assert!(matches!(
        Checkpoint::from_bytes(&extra),
        Err(CheckpointErrorKind::TrailingBytes(1))
    ));
    let mut foreign = bytes.clone();
    foreign[0] = b'X';
    assert!(matches!(
        Checkpoint::from_bytes(&foreign),
        Err(CheckpointErrorKind::BadMagic(_))
    ));
    let mut future = bytes.clone();
    future[8..12].copy_from_slice(&2u32.to_le_bytes());
    assert!(matches!(
        Checkpoint::from_bytes(&future),
        Err(CheckpointErrorKind::Version { found: 2, .. })
    ));
    let mut inconsistent = original.clone();
    inconsistent.scene_adam.m.sh.pop();
    assert!(matches!(
        save(&path, &inconsistent).unwrap_err().kind,
        CheckpointErrorKind::Inconsistent(_)
    ));
    assert!(matches!(
        load(&dir.path().join("missing.ckpt")).unwrap_err().kind,
        CheckpointErrorKind::Io(_)
    ));
}
