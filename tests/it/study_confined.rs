//! The confined study (Sec. VI.C) and the studies' determinism.

use ctrvs::config::{Config, ContactModel, LawName};
use ctrvs::study::{StudyKind, StudyOptions, run_study};

use crate::support::geometry_study;

fn confined(runs: usize) -> ctrvs::study::StudyReport {
    let laws = vec![LawName::Mfvs, LawName::JoCn, LawName::JoRobust];
    geometry_study(&Config::default(), StudyKind::Confined, runs, 1, laws)
}

/// The half of the paper's claim that the plant reproduces: SRVS-JO-CN and
/// our jo-robust keep the (scaled) condition number far lower than MFVS in
/// the channel, run by run as well as on average.
#[test]
fn jo_laws_keep_a_lower_maximum_cond_than_mfvs_in_the_channel() {
    let r = confined(6);
    let mfvs = &r.overall[0];
    for jo in &r.overall[1..] {
        assert!(
            jo.max_cond.mean < mfvs.max_cond.mean && jo.peak_cond < mfvs.peak_cond,
            "{:?} max cond {} (peak {}) vs MFVS {} (peak {})",
            jo.law,
            jo.max_cond.mean,
            jo.peak_cond,
            mfvs.max_cond.mean,
            mfvs.peak_cond
        );
    }
    // Every run's target was proven reachable with the tube inside.
    assert_eq!(r.unreachable, 0);
}

/// The other half (Table 3: JO-CN 100 % vs MFVS 12.5 %) does NOT hold on
/// this plant, even with scaled joints, a feasibility-checked target and
/// an open way (the oracle reaches every draw): in contact the Jacobian
/// depends on the direction of motion, JO-CN's PSO keeps the free-space
/// estimate, and the marker runs off the image in every run (see
/// docs/servo.md; MFVS fails too). Kept, ignored, so the claim stays
/// runnable: `cargo test -- --ignored`.
#[test]
#[ignore = "the plant does not reproduce Table 3's success ordering; see docs/servo.md"]
fn jo_cn_succeeds_more_often_than_mfvs_in_the_channel() {
    let r = confined(6);
    let (mfvs, jo) = (&r.overall[0], &r.overall[1]);
    assert!(
        jo.success_rate > mfvs.success_rate,
        "JO-CN {} vs MFVS {}",
        jo.success_rate,
        mfvs.success_rate
    );
}

/// Where the wall straightens the tube (the bending contact, the default)
/// the reference's way is open (`study_oracle.rs`), yet in contact the Jacobian depends on
/// the direction of motion: every estimate from past motions goes wrong
/// there. Our law re-measures J by Eq. 7's jogs when the marker goes
/// against its prediction, and reaches the target in nearly every draw
/// where SRVS-JO-CN and MFVS reach none.
#[test]
fn jo_robust_reaches_through_the_bending_channel_where_the_literal_laws_do_not() {
    let mut base = Config::default();
    base.study.confined.contact.model = ContactModel::Bending;
    let laws = vec![LawName::Mfvs, LawName::JoCn, LawName::JoRobust];
    let r = geometry_study(&base, StudyKind::Confined, 20, 1, laws);
    let (mfvs, jo_cn, ours) = (&r.overall[0], &r.overall[1], &r.overall[2]);
    assert!(
        ours.success_rate >= 0.9 && mfvs.success_rate <= 0.25 && jo_cn.success_rate <= 0.25,
        "success: ours {}, MFVS {}, JO-CN {}",
        ours.success_rate,
        mfvs.success_rate,
        jo_cn.success_rate
    );
}

/// With q1's break-away 20 % above the default (1.2 mm), friction holds
/// the tube against the wall for a whole q1 jog of the re-measurement (1
/// motor rad, ~1.3 mm of drive, some of it lost to backlash). The
/// re-measurement then jogs q1 again at twice the length instead of giving
/// up and leaving the servo on the estimate the marker had contradicted
/// (which reached 49 % of 100 draws on seed 1).
#[test]
fn jo_robust_re_measures_past_a_friction_that_holds_its_jog() {
    let mut base = Config::default();
    base.study.confined.contact.model = ContactModel::Bending;
    base.study.confined.contact.breakaway[0] = 1.2;
    let r = geometry_study(&base, StudyKind::Confined, 20, 2, vec![LawName::JoRobust]);
    let ours = &r.overall[0];
    assert!(ours.success_rate >= 0.9, "success {}", ours.success_rate);
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let opts = StudyOptions {
        kind: StudyKind::Noise,
        runs: 3,
        seed: 9,
        laws: LawName::ALL.to_vec(),
        geometry_only: true,
    };
    let run_with = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap_or_else(|e| panic!("{e}"));
        pool.install(|| run_study(&Config::default(), &opts, &|| {}))
            .unwrap_or_else(|e| panic!("{e}"))
    };
    let (a, b) = (run_with(1), run_with(2));
    assert_eq!(format!("{:?}", a.levels), format!("{:?}", b.levels));
    let rows = |r: &ctrvs::study::StudyReport| -> Vec<_> {
        // Compared as CSV text: NaN fields (marker lost) are != themselves.
        r.runs
            .iter()
            .flat_map(|x| {
                x.result
                    .rows
                    .iter()
                    .map(ctrvs::study::output::step_csv_line)
            })
            .collect()
    };
    assert_eq!(rows(&a), rows(&b));
    // A different seed gives different draws.
    let mut other = opts.clone();
    other.seed = 10;
    let c = run_study(&Config::default(), &other, &|| {}).unwrap_or_else(|e| panic!("{e}"));
    assert_ne!(format!("{:?}", a.levels), format!("{:?}", c.levels));
}
