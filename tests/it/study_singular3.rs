//! Singular configuration 3 (Sec. VI.B.3, Figs. 8-9): reaching the
//! principal point asks for a translation along the optical axis.

use ctrvs::config::{Config, LawName};
use ctrvs::study::{LawSummary, StudyKind};

use crate::support::geometry_study;

fn singular3(config: &Config, runs: usize, seed: u64) -> Vec<LawSummary> {
    let laws = vec![LawName::Mfvs, LawName::JoCn];
    let r = geometry_study(config, StudyKind::Singular3, runs, seed, laws);
    r.levels[0].laws.clone()
}

#[test]
fn with_the_inner_tube_hidden_mfvs_cond_explodes_and_jo_cn_stays_low() {
    let laws = singular3(&Config::default(), 100, 11);
    let (mfvs, jo) = (&laws[0], &laws[1]);
    assert!(
        mfvs.peak_cond >= 100.0 * jo.peak_cond,
        "MFVS peak {} vs JO-CN peak {}",
        mfvs.peak_cond,
        jo.peak_cond
    );
    assert!(jo.max_cond.mean <= 10.0, "JO-CN max cond {:?}", jo.max_cond);
}

#[test]
fn with_the_inner_tube_out_the_camera_tilts_and_no_law_meets_the_singularity() {
    let mut config = Config::default();
    config.study.singular3.inner_extension_mm = 50.0;
    let laws = singular3(&config, 40, 11);
    for law in &laws {
        assert!(
            law.peak_cond < 100.0,
            "{:?} peak {}",
            law.law,
            law.peak_cond
        );
        assert_eq!(law.success_rate, 1.0, "{:?}", law.law);
    }
}

/// With the inner tube hidden the jogs of q1 and q3 move the marker a few
/// pixels, no more than the U(±5 px) detection noise, so one frame per
/// initialisation pose leaves J0 far from the truth. Averaging frames at
/// the standing poses brings every law's estimate closer and does not
/// cost successes.
#[test]
fn averaging_frames_at_each_init_pose_gives_a_closer_estimate() {
    let one = singular3(&Config::default(), 40, 11);
    let mut config = Config::default();
    config.servo.init_frames_per_pose = 9;
    let nine = singular3(&config, 40, 11);
    for (a, b) in one.iter().zip(&nine) {
        assert!(
            b.jacobian_error.mean < 0.7 * a.jacobian_error.mean,
            "{:?}: J error {} with 9 frames vs {} with 1",
            a.law,
            b.jacobian_error.mean,
            a.jacobian_error.mean
        );
        assert!(b.success_rate >= a.success_rate, "{:?}", a.law);
    }
}

/// With the inner tube hidden at its lower limit and q1 retracting towards
/// its own, a noisy estimate can leave only q3 free, which rolls the camera
/// and cannot bring the marker in. jo-robust then measures J afresh where
/// the limits stop it (robust.rs, item 7) and finds the tube's extension,
/// so it reaches the target at least as often as MFVS and in 95 % of runs
/// (it failed in 6-17 % of them on seeds 1-12 before it re-measured),
/// with a lower mean max cond.
#[test]
fn jo_robust_reaches_the_target_where_the_limits_stop_its_first_estimate() {
    let laws = vec![LawName::Mfvs, LawName::JoRobust];
    let r = geometry_study(&Config::default(), StudyKind::Singular3, 100, 11, laws);
    let (mfvs, ours) = (&r.levels[0].laws[0], &r.levels[0].laws[1]);
    assert!(
        ours.success_rate >= 0.95 && ours.success_rate >= mfvs.success_rate,
        "jo-robust {} vs MFVS {}",
        ours.success_rate,
        mfvs.success_rate
    );
    assert!(
        ours.max_cond.mean < mfvs.max_cond.mean,
        "max cond {:?} vs {:?}",
        ours.max_cond,
        mfvs.max_cond
    );
}
