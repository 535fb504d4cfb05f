//! The noise study (Figs. 6-7): the orderings the paper reports.

use ctrvs::config::{Config, LawName};
use ctrvs::study::{StudyKind, StudyReport};

use crate::support::geometry_study;

fn noise_study(runs: usize, seed: u64, laws: Vec<LawName>) -> StudyReport {
    geometry_study(&Config::default(), StudyKind::Noise, runs, seed, laws)
}

#[test]
fn noise_study_shows_the_papers_orderings() {
    let r = noise_study(8, 3, vec![LawName::Mfvs, LawName::JoCn]);
    assert_eq!(r.levels.len(), 4);
    let mut last = [0.0_f64; 2];
    for level in &r.levels {
        let (mfvs, jo) = (&level.laws[0], &level.laws[1]);
        // Fig. 7: JO-CN keeps a lower average cond than MFVS at every level.
        assert!(
            jo.avg_cond.mean < mfvs.avg_cond.mean,
            "U(±{}): JO-CN {} vs MFVS {}",
            level.noise_px,
            jo.avg_cond.mean,
            mfvs.avg_cond.mean
        );
        // Fig. 6: every law follows the reference worse as noise grows.
        for (i, s) in level.laws.iter().enumerate() {
            assert!(
                s.distance_px.mean > last[i],
                "{:?} at U(±{}): {} after {}",
                s.law,
                level.noise_px,
                s.distance_px.mean,
                last[i]
            );
            last[i] = s.distance_px.mean;
        }
    }
    // At the lowest level every run of both laws reaches the target.
    assert_eq!(r.levels[0].laws[0].success_rate, 1.0);
    assert_eq!(r.levels[0].laws[1].success_rate, 1.0);
}

/// Issue #11's noise target for our law, on a seed no choice was made on:
/// at every level it succeeds at least as often as MFVS and follows the
/// reference trajectory more closely.
#[test]
fn jo_robust_beats_mfvs_at_every_noise_level() {
    let r = noise_study(40, 9, vec![LawName::Mfvs, LawName::JoRobust]);
    for level in &r.levels {
        let (mfvs, ours) = (&level.laws[0], &level.laws[1]);
        assert!(
            ours.success_rate >= mfvs.success_rate,
            "U(±{}): success {} vs MFVS {}",
            level.noise_px,
            ours.success_rate,
            mfvs.success_rate
        );
        assert!(
            ours.distance_px.mean < mfvs.distance_px.mean,
            "U(±{}): distance {} vs MFVS {}",
            level.noise_px,
            ours.distance_px.mean,
            mfvs.distance_px.mean
        );
    }
}
