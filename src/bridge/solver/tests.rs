//! Unit tests of the checks [`super::Problem`] makes before values cross the bridge.

use super::*;

fn message(result: Result<impl std::fmt::Debug, SolverError>) -> String {
    match result {
        Err(SolverError::InvalidInput(m)) => m,
        other => panic!("expected InvalidInput, got {other:?}"),
    }
}

#[test]
fn non_finite_blocks_and_zero_quaternions_are_refused_before_ceres() {
    let mut problem = Problem::new();
    let m = message(problem.add_block(&[1.0, f64::NAN, 0.0]));
    assert!(m.contains("value 1 is NaN"), "{m}");
    assert!(message(problem.add_block(&[f64::INFINITY])).contains("inf"));
    assert_eq!(problem.num_blocks(), 0);

    // Zero is a fine translation or point, not a quaternion.
    let zero = problem.add_block(&[0.0; 4]).unwrap();
    let m = message(problem.set_quaternion_manifold(zero));
    assert!(m.contains("norm 0"), "{m}");
    let tiny = problem.add_block(&[1e-13, 0.0, 0.0, 0.0]).unwrap();
    assert!(message(problem.set_quaternion_manifold(tiny)).contains("not a rotation"));

    let q = problem.add_block(&[1.0, 0.0, 0.0, 0.0]).unwrap();
    problem.set_quaternion_manifold(q).unwrap();
    assert!(message(problem.set_values(q, &[0.0; 4])).contains("not a rotation"));
    assert!(message(problem.set_values(q, &[f64::NAN, 0.0, 0.0, 0.0])).contains("NaN"));
    problem.set_values(q, &[0.0, 1.0, 0.0, 0.0]).unwrap();
    // Without a manifold, zeros are values like any other; NaN is not.
    problem.set_values(zero, &[0.0; 4]).unwrap();
    assert!(message(problem.set_values(zero, &[0.0, 0.0, f64::NAN, 0.0])).contains("NaN"));
    assert!(message(problem.set_lower_bound(zero, 0, f64::NAN)).contains("NaN"));
    problem.set_lower_bound(zero, 0, f64::NEG_INFINITY).unwrap();
}

#[test]
fn non_finite_observations_are_refused() {
    let mut problem = Problem::new();
    let r = problem.add_block(&[1.0, 0.0, 0.0, 0.0]).unwrap();
    let t = problem.add_block(&[0.0; 3]).unwrap();
    let x = problem.add_block(&[0.0, 0.0, 5.0]).unwrap();
    let k = problem.add_block(&[100.0, 50.0, 50.0]).unwrap();
    let pixel = Vector2::new(f64::NAN, 1.0);
    let m = message(problem.add_reprojection(
        r,
        t,
        x,
        k,
        CameraModel::SimplePinhole,
        pixel,
        Loss::Trivial,
    ));
    assert!(m.contains("observed pixel"), "{m}");
    let s = problem.add_block(&[1.0]).unwrap();
    let bearing = Vector3::new(0.0, f64::INFINITY, 0.0);
    assert!(message(problem.add_bearing(t, x, s, bearing, Loss::Trivial)).contains("bearing"));
    assert_eq!(problem.num_residual_blocks(), 0);
}
