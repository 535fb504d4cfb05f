//! Helpers that several test modules share.

use std::process::{Command, Output};

use ctrvs::config::{Config, LawName};
use ctrvs::study::{StudyKind, StudyOptions, StudyReport, run_study};
use ctrvs::trace::StepRecord;

/// Runs the `ctrvs` binary cargo built, from the repository root.
pub fn ctrvs(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ctrvs"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap_or_else(|e| panic!("cannot run ctrvs: {e}"))
}

/// Runs a geometry-only study of `kind` on `config`.
pub fn geometry_study(
    config: &Config,
    kind: StudyKind,
    runs: usize,
    seed: u64,
    laws: Vec<LawName>,
) -> StudyReport {
    let opts = StudyOptions {
        kind,
        runs,
        seed,
        laws,
        geometry_only: true,
    };
    run_study(config, &opts, &|| {}).unwrap_or_else(|e| panic!("{e}"))
}

/// A plausible servo step row with the marker at column `u`, for run logs
/// written by hand.
pub fn step_row(step: usize, u: f64) -> StepRecord {
    StepRecord {
        step,
        t_s: step as f64 * 0.03,
        u,
        v: 240.0 + (400.0 - u) * 0.5,
        target_u: 320.0,
        target_v: 240.0,
        ref_u: u - 10.0,
        ref_v: 240.0,
        error_px: (u - 320.0).abs(),
        dq1: 0.1,
        dq2: -0.1,
        dq3: 0.01,
        q1: 50.0,
        q2: 50.0,
        q3: 0.0,
        j11: -20.0,
        j12: 35.0,
        j13: 4.0,
        j21: 30.0,
        j22: 10.0,
        j23: -60.0,
        cond: 10.0 + step as f64,
        kappa: 0.5,
        pso_iterations: 0,
        detect_ms: 1.0,
    }
}

/// "debug build" or "release build", for the timings the tests print:
/// a latency means little without the build it was measured on.
pub fn build_kind() -> &'static str {
    if cfg!(debug_assertions) {
        "debug build"
    } else {
        "release build"
    }
}

/// An MJPG AVI cut in its header: OpenCV's AVI reader prints its own
/// complaint straight to standard error ("Unexpected element. Expected:
/// LIST. Got: ."), past its log level.
pub fn avi_cut_in_its_header(dir: &std::path::Path) -> std::path::PathBuf {
    use opencv::core::{Mat, Scalar, Size};
    use opencv::prelude::*;
    use opencv::videoio::VideoWriter;
    let whole = dir.join("whole.avi");
    let fourcc = VideoWriter::fourcc('M', 'J', 'P', 'G').expect("fourcc");
    let mut writer =
        VideoWriter::new(&whole, fourcc, 10.0, Size::new(64, 48), true).expect("writer");
    let frame = Mat::new_rows_cols_with_default(48, 64, opencv::core::CV_8UC3, Scalar::all(90.0))
        .expect("frame");
    for _ in 0..4 {
        writer.write(&frame).expect("write");
    }
    writer.release().expect("release");
    let bytes = std::fs::read(&whole).expect("read");
    let cut = dir.join("cut.avi");
    std::fs::write(&cut, &bytes[..bytes.len().min(300)]).expect("write");
    cut
}
