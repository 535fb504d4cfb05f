//! The studies' oracle: Eq. 5 and Eq. 6 with the plant's true Jacobian
//! (`study::oracle`), which judges whether a draw can be finished by
//! servoing along the reference's way at all.

use ctrvs::config::{Config, ContactModel, LawName};
use ctrvs::servo::{FailReason, Outcome};
use ctrvs::study::StudyKind;
use ctrvs::study::oracle::run_oracle;

use crate::support::geometry_study;

#[test]
fn the_true_jacobian_servo_reaches_the_target_in_free_space() {
    let outcome = run_oracle(&Config::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(outcome, Outcome::Reached);
}

#[test]
fn a_joint_limit_on_the_way_stops_the_true_jacobian_servo() {
    // The Table 2 start sees the marker ~265 px from the target; +-1 mm and
    // +-1 degree around the start cannot move it there.
    let mut config = Config::default();
    config.motors.q_min = [49.0, 49.0, -1.0];
    config.motors.q_max = [51.0, 51.0, 1.0];
    let outcome = run_oracle(&config).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(outcome, Outcome::Failed(FailReason::JointLimit));
}

fn stick_slip_oracle_reached(width_mm: f64) -> (usize, usize) {
    let mut base = Config::default();
    base.study.confined.contact.model = ContactModel::StickSlip;
    base.study.confined.width_mm = width_mm;
    oracle_reached(&base)
}

fn oracle_reached(base: &Config) -> (usize, usize) {
    let runs = 6;
    let r = geometry_study(base, StudyKind::Confined, runs, 1, vec![LawName::Mfvs]);
    assert_eq!(r.levels[0].oracle_reached, r.oracle_reached);
    (r.oracle_reached, runs)
}

/// The measurement behind docs/servo.md's reading of the stick-slip
/// variant of the confined study: in the Fig. 11 channel (16 mm wide) its
/// rigid wall holds the tube on the way even for the true Jacobian, while
/// a channel 28 mm wide lets it through.
#[test]
fn the_stick_slip_channel_blocks_the_servo_way_and_a_wide_one_does_not() {
    let (narrow, runs) = stick_slip_oracle_reached(16.0);
    let (wide, _) = stick_slip_oracle_reached(28.0);
    assert!(
        narrow < runs / 2,
        "16 mm: the oracle reached {narrow} of {runs}"
    );
    assert_eq!(wide, runs, "28 mm: the oracle reached {wide} of {runs}");
}

/// Under the bending contact (the default) the wall straightens the tube
/// instead of holding it, and the reference's way through the channel is
/// open: the oracle, planning on the Jacobian past the friction's
/// break-away, reaches every draw. (On the local Jacobian, zero while
/// friction holds the tube, it stopped in most of them.)
#[test]
fn the_bending_channel_leaves_the_servo_way_open() {
    let mut base = Config::default();
    base.study.confined.contact.model = ContactModel::Bending;
    let (reached, runs) = oracle_reached(&base);
    assert_eq!(
        reached, runs,
        "bending: the oracle reached {reached} of {runs}"
    );
}
