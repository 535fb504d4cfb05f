//! Broyden's update (Eq. 18) and the condition number (Eq. 20).

use ctrvs::servo::SkipReason;
use ctrvs::servo::jacobian::{Jacobian, Pixel, broyden_update, cond, update_guard};
use ctrvs::units::JointVector;
use proptest::prelude::*;

#[test]
fn kappa_one_satisfies_the_secant_condition() {
    let j = Jacobian::new(8.7, 2.2, 98.7, -8.8, 2.0, -694.7);
    let dq = JointVector::new(-0.5, 0.46, 0.01);
    let dx = Pixel::new(-7.0, -6.8);
    let j1 = broyden_update(&j, &dq, &dx, 1.0);
    assert!((j1 * dq - dx).norm() < 1e-9, "J' dq = {:?}", j1 * dq);
    // A smaller rate moves only part of the way (no overshoot).
    let jh = broyden_update(&j, &dq, &dx, 0.5);
    let miss_half = (jh * dq - dx).norm();
    let miss_none = (j * dq - dx).norm();
    assert!((miss_half - 0.5 * miss_none).abs() < 1e-9);
}

#[test]
fn update_changes_j_only_along_dq() {
    let j = Jacobian::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.5);
    let dq = JointVector::new(1.0, 0.0, 0.0);
    let j1 = broyden_update(&j, &dq, &Pixel::new(10.0, -3.0), 1.0);
    // Directions orthogonal to dq map as before (minimum Frobenius change).
    let ortho = JointVector::new(0.0, 0.3, -0.7);
    assert!((j1 * ortho - j * ortho).norm() < 1e-12);
}

#[test]
fn guards_skip_tiny_and_noise_motions() {
    let dq = JointVector::new(1e-6, 0.0, 0.0);
    assert_eq!(
        update_guard(&dq, &Pixel::new(5.0, 0.0), 1e-4, 0.5),
        Err(SkipReason::TinyStep)
    );
    let dq = JointVector::new(0.5, 0.0, 0.0);
    assert_eq!(
        update_guard(&dq, &Pixel::new(0.2, 0.1), 1e-4, 0.5),
        Err(SkipReason::BelowNoiseFloor)
    );
    assert_eq!(update_guard(&dq, &Pixel::new(2.0, 0.0), 1e-4, 0.5), Ok(()));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, rng_seed: proptest::test_runner::RngSeed::Fixed(7), ..ProptestConfig::default() })]

    #[test]
    fn secant_holds_for_any_motion(
        j in prop::array::uniform6(-100.0f64..100.0),
        dq in prop::array::uniform3(-2.0f64..2.0),
        dx in prop::array::uniform2(-20.0f64..20.0),
    ) {
        let dq = JointVector::from(dq);
        prop_assume!(dq.norm() > 1e-3);
        let j = Jacobian::from_row_slice(&j);
        let dx = Pixel::from(dx);
        let j1 = broyden_update(&j, &dq, &dx, 1.0);
        prop_assert!((j1 * dq - dx).norm() < 1e-8 * (1.0 + j.norm()));
    }

    #[test]
    fn cond_is_at_least_one(j in prop::array::uniform6(-100.0f64..100.0)) {
        let c = cond(&Jacobian::from_row_slice(&j));
        prop_assert!(c >= 1.0 - 1e-12);
    }
}
