use super::*;
use crate::train::params::GAUSSIAN_GROUPS;
use rand::{Rng, RngCore, SeedableRng};

fn checkpoint() -> (Checkpoint, ChaCha8Rng) {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let n = 7;
    let mut random =
        |len: usize| -> Vec<f32> { (0..len).map(|_| rng.gen_range(-3.0..3.0)).collect() };
    // The five Gaussian groups and one more (an SDF value per pivot, 9 per Gaussian).
    let table: Vec<(&str, usize)> = GAUSSIAN_GROUPS
        .iter()
        .map(|g| (g.name, g.stride))
        .chain([("sdf", 9)])
        .collect();
    let mut groups: Vec<GroupState> = table
        .iter()
        .map(|&(name, stride)| GroupState {
            name: name.to_string(),
            stride,
            values: random(stride * n),
            m: random(stride * n),
            v: random(stride * n),
        })
        .collect();
    // Subnormals and signed zeros survive (a NaN is refused on load: no run could resume it).
    groups[4].v[3] = f32::from_bits(0x0000_1234);
    groups[4].v[4] = -0.0;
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
        options: serde_json::json!({"train": {"steps": 10, "mcmc": {"cap_max": 7}}}),
        sh_degree: 3,
        groups,
        groups_adam_step: 1234,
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
    // Compare bytes (and the subnormal's bits).
    assert_eq!(bits(&loaded), bits(&original));
    assert_eq!(loaded.groups[4].v[3].to_bits(), 0x0000_1234);
    assert_eq!(loaded.groups[5].name, "sdf");
    assert_eq!(loaded.options, original.options);
    assert_eq!(loaded.cam_from_world, original.cam_from_world);
    assert_eq!(loaded.points_world, original.points_world);
    assert_eq!(loaded.pose_adam, original.pose_adam);
    assert_eq!(loaded.point_ids, original.point_ids);
    assert_eq!(loaded.rng, original.rng);
    let mut restored = loaded.rng.restore();
    let expected: Vec<u64> = (0..10).map(|_| rng.next_u64()).collect();
    let got: Vec<u64> = (0..10).map(|_| restored.next_u64()).collect();
    assert_eq!(got, expected);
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
    future[8..12].copy_from_slice(&3u32.to_le_bytes());
    assert!(matches!(
        Checkpoint::from_bytes(&future),
        Err(CheckpointErrorKind::Version { found: 3, .. })
    ));
    let mut inconsistent = original.clone();
    inconsistent.groups[5].m.pop();
    assert!(matches!(
        save(&path, &inconsistent).unwrap_err().kind,
        CheckpointErrorKind::Inconsistent(_)
    ));
    assert!(matches!(
        load(&dir.path().join("missing.ckpt")).unwrap_err().kind,
        CheckpointErrorKind::Io(_)
    ));
}
