//! `ctrvs report RUN.csv --out DIR` on a run log written by record.rs: every
//! servo run gets its four plots as PNG and SVG; a bad file is one clear line.

use crate::support::step_row;
use std::process::Command;

use ctrvs::record::RunLog;

#[test]
fn report_plots_each_servo_run_of_a_console_log() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut log = RunLog::create(dir.path(), "t").expect("log");
    log.event(0.0, "STOPPED", "console started").expect("event");
    for s in 1..=8 {
        log.step("SERVO", "mfvs", &step_row(s, 400.0 - 10.0 * s as f64))
            .expect("step");
    }
    log.event(1.0, "DONE", "target reached in 8 steps")
        .expect("event");
    for s in 1..=5 {
        log.step("SERVO", "jo-cnd", &step_row(s, 330.0 - 2.0 * s as f64))
            .expect("step");
    }
    let out = dir.path().join("plots");
    let res = Command::new(env!("CARGO_BIN_EXE_ctrvs"))
        .arg("report")
        .arg(log.path())
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run");
    let stdout = String::from_utf8_lossy(&res.stdout);
    assert!(
        res.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&res.stderr)
    );
    for kind in ["trajectory", "cond", "error", "increments"] {
        for (n, law) in [(1, "mfvs"), (2, "jo-cnd")] {
            for ext in ["png", "svg"] {
                let f = out.join(format!("{kind}_{n:02}_{law}.{ext}"));
                assert!(f.exists(), "missing {}", f.display());
            }
        }
    }
    assert!(stdout.contains("target reached in 8 steps"));
}

#[test]
fn report_on_a_non_run_log_is_one_clear_line() {
    let dir = tempfile::tempdir().expect("tmp");
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "a,b\n1,2\n").expect("write");
    let res = Command::new(env!("CARGO_BIN_EXE_ctrvs"))
        .args(["report"])
        .arg(&bad)
        .args(["--out"])
        .arg(dir.path())
        .output()
        .expect("run");
    assert_eq!(res.status.code(), Some(2));
    let err = String::from_utf8_lossy(&res.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("not a ctrvs run log"), "{err}");
}
