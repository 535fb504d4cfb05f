//! Singular configuration 3 (Sec. VI.B.3, Figs. 8-9): reaching the
//! principal point asks for a translation along the optical axis.

use ctrvs::config::{Config, LawName};
use ctrvs::study::{LawSummary, StudyKind, StudyOptions, run_study};

fn singular3(config: &Config, runs: usize, seed: u64) -> Vec<LawSummary> {
    let opts = StudyOptions {
        kind: StudyKind::Singular3,
        runs,
        seed,
        laws: vec![LawName::Mfvs, LawName::JoCn],
        geometry_only: true,
    };
    let r = run_study(config, &opts, &|| {}).unwrap_or_else(|e| panic!("{e}"));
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
