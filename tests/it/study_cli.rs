//! `ctrvs sim` as a user runs it.

use crate::support::ctrvs;

/// Runs `ctrvs` with `args`, which must succeed; its stdout.
fn ctrvs_ok(args: &[&str]) -> String {
    let out = ctrvs(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn json_is_the_last_line_with_every_law() {
    let stdout = ctrvs_ok(&[
        "sim",
        "--study",
        "singular3",
        "--runs",
        "2",
        "--geometry-only",
        "--json",
    ]);
    let last = stdout.lines().last().unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(last).unwrap_or_else(|e| panic!("{e}: {last}"));
    assert_eq!(v["study"], "singular3");
    assert!(
        v["oracle_reached"].as_u64().is_some_and(|n| n <= 2),
        "{last}"
    );
    for law in ["mfvs", "gp", "jo-cn", "jo-cnd", "jo-robust"] {
        let l = &v["laws"][law];
        for key in [
            "success_rate",
            "avg_cond",
            "max_cond",
            "distance_px",
            "quality",
            "steps",
            "jacobian_error",
            "jacobian_error_max",
        ] {
            assert!(l.get(key).is_some(), "{law}.{key} missing in {last}");
        }
    }
}

#[test]
fn noise_json_has_four_levels() {
    let stdout = ctrvs_ok(&[
        "sim",
        "--study",
        "noise",
        "--runs",
        "1",
        "--geometry-only",
        "--json",
        "--laws",
        "mfvs,jo-cn",
    ]);
    let v: serde_json::Value =
        serde_json::from_str(stdout.lines().last().unwrap_or_default()).unwrap_or_default();
    let levels = v["levels"].as_array().cloned().unwrap_or_default();
    let noise: Vec<f64> = levels
        .iter()
        .filter_map(|l| l["noise_px"].as_f64())
        .collect();
    assert_eq!(noise, vec![5.0, 10.0, 15.0, 20.0]);
    assert!(levels[0]["laws"]["jo-cn"].is_object());
    assert!(
        levels[0]["laws"]["gp"].is_null(),
        "only the requested laws run"
    );
}

#[test]
fn out_dir_gets_run_csvs_summary_and_plots() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let d = dir.path().to_string_lossy().to_string();
    ctrvs_ok(&[
        "sim",
        "--study",
        "confined",
        "--runs",
        "1",
        "--geometry-only",
        "--laws",
        "mfvs",
        "--out",
        &d,
    ]);
    for f in [
        "summary.csv",
        "run_mfvs_0000.csv",
        "bars_max_cond.png",
        "bars_max_cond.svg",
        "trajectory_mfvs.png",
        "cond_mfvs.svg",
    ] {
        assert!(dir.path().join(f).exists(), "{f} missing");
    }
    let csv = std::fs::read_to_string(dir.path().join("run_mfvs_0000.csv")).unwrap_or_default();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(ctrvs::study::output::STUDY_CSV_HEADER));
    assert!(lines.count() > 0);
    // The success chart puts the oracle beside the laws.
    let svg = std::fs::read_to_string(dir.path().join("bars_success.svg")).unwrap_or_default();
    assert!(
        svg.contains("MFVS") && svg.contains("oracle (true J)"),
        "{svg}"
    );
}

#[test]
fn bad_arguments_fail_with_one_line() {
    for (args, needle) in [
        (vec!["sim", "--study", "bogus"], "unknown study 'bogus'"),
        (
            vec!["sim", "--study", "noise", "--laws", "mfvs,pid"],
            "unknown law 'pid'",
        ),
        (vec!["sim", "--study", "noise", "--runs", "0"], "--runs"),
        (
            vec!["sim", "--study", "confined", "--sweep", "servo.kappa"],
            "expected KEY=V1,V2",
        ),
        (
            vec!["sim", "--study", "confined", "--sweep", "servo.nope=1,2"],
            "no such key",
        ),
        (
            vec![
                "sim",
                "--study",
                "confined",
                "--sweep",
                "servo.kappa_max=1,9",
            ],
            "servo.kappa_max",
        ),
    ] {
        let out = ctrvs(&args);
        // Bad input, flags and swept values alike: exit 2, as elsewhere.
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(
            stderr
                .lines()
                .next()
                .is_some_and(|l| l.contains(needle) || l.starts_with("error:"))
        );
    }
}

#[test]
fn full_pipeline_renders_and_detects() {
    let stdout = ctrvs_ok(&[
        "sim",
        "--study",
        "singular3",
        "--runs",
        "1",
        "--laws",
        "jo-cn",
        "--json",
    ]);
    assert!(stdout.contains("full pipeline"), "{stdout}");
    let v: serde_json::Value =
        serde_json::from_str(stdout.lines().last().unwrap_or_default()).unwrap_or_default();
    assert!(
        v["laws"]["jo-cn"]["steps"].as_f64().unwrap_or(0.0) >= 1.0,
        "{stdout}"
    );
}

#[test]
fn a_sweep_prints_one_row_per_value_and_law_and_writes_its_files() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let stdout = ctrvs_ok(&[
        "sim",
        "--study",
        "singular3",
        "--runs",
        "2",
        "--geometry-only",
        "--laws",
        "mfvs,jo-robust",
        "--sweep",
        "servo.eta_px=8,12",
        "--json",
        "--out",
        dir.path().to_str().unwrap_or_default(),
    ]);
    let last = stdout.lines().last().unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(last).unwrap_or_else(|e| panic!("{e}: {last}"));
    assert_eq!(v["sweep"], "servo.eta_px");
    let rows = v["rows"].as_array().cloned().unwrap_or_default();
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[1]["value"], 12.0);
    assert!(rows[0]["laws"]["jo-robust"]["success_rate"].is_number());
    let csv = std::fs::read_to_string(dir.path().join("sweep.csv")).unwrap_or_default();
    assert_eq!(csv.lines().count(), 1 + 2 * 2, "{csv}");
    assert!(dir.path().join("sweep_success.png").exists());
}

#[test]
fn a_sweep_value_where_no_run_starts_says_why_instead_of_nan() {
    // 0.2 rad of play on q3 swallows the initialisation's 0.05 rad jog, so
    // the marker does not move and every initialisation is refused.
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let stdout = ctrvs_ok(&[
        "sim",
        "--study",
        "confined",
        "--runs",
        "2",
        "--geometry-only",
        "--laws",
        "mfvs",
        "--sweep",
        "study.confined.backlash_rad[2]=0.009,0.2",
        "--out",
        dir.path().to_str().unwrap_or_default(),
    ]);
    assert!(!stdout.contains("NaN"), "{stdout}");
    let refused = stdout
        .lines()
        .find(|l| l.starts_with("0.2 "))
        .unwrap_or_default();
    assert!(refused.contains("init_refused:2"), "{stdout}");
    assert!(refused.contains('—'), "{stdout}");
    assert!(dir.path().join("sweep_success.png").exists());
}
