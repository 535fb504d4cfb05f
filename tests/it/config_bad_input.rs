//! Issue #9, config side: the inputs of rows 3, 4, 6, 8 and 9 and of the
//! smaller findings, run through the real binary. Each must be refused with
//! one clear line and exit 2, never a panic (exit 101), an abort or a hang.

use crate::support::ctrvs;
use std::path::{Path, PathBuf};
use std::process::Output;

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap_or_else(|e| panic!("{e}"));
    path
}

/// Exit 2 and exactly one line on stderr containing `want`; returns it.
fn refused(o: &Output, want: &str) -> String {
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
    assert!(stderr.contains(want), "want {want:?} in: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

/// The one-key configs of the issue, each with the line its refusal names.
const BAD_VALUES: &[(&str, &str)] = &[
    // Row 3 and 6: the capture thread and `sim` panicked on NonFinite noise.
    (
        "[plant]\nnoise_px = 1e308\n",
        "cfg.toml:2: plant.noise_px: must be between 0 and 100, got 1e308",
    ),
    // Row 4: the control thread panicked converting seconds to a Duration.
    (
        "[motors]\nstep_duration_s = 1e308\n",
        "cfg.toml:2: motors.step_duration_s: must be between 0.001 and 10, got 1e308",
    ),
    // Row 6: `hw jog` panicked the same way.
    (
        "[motors]\nstep_duration_s = 1e18\n",
        "cfg.toml:2: motors.step_duration_s: must be between 0.001 and 10, got 1e18",
    ),
    // Row 8: extra elements were dropped silently.
    (
        "[motors]\nq_min = [20, 0, -180, 999]\n",
        "cfg.toml:2: motors.q_min: expected an array of exactly 3 numbers, got 4 elements",
    ),
    (
        "[plant]\nmarker_mm = [80, 20, 150, \"junk\", {a = 1}]\n",
        "cfg.toml:2: plant.marker_mm: expected an array of exactly 3 numbers, got 5 elements",
    ),
    // Smaller findings: the oversized key is the one named ...
    (
        "[console]\njog_fine_rad = [5.0, 0.2, 0.02]\n",
        "cfg.toml:2: console.jog_fine_rad: jog steps must not exceed motors.max_step_rad",
    ),
    // ... and no Rust type names reach the operator.
    (
        "camera = 5\n",
        "cfg.toml:1: camera: invalid type: integer `5`, expected a table",
    ),
    (
        "[safety]\nheartbeat_timeout_ms = 99999999999999999999\n",
        "cfg.toml:2: safety.heartbeat_timeout_ms: invalid type: integer `99999999999999999999`, expected a whole number >= 0",
    ),
];

#[test]
fn issue_values_are_refused_by_check_config_in_one_line() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    for (text, want) in BAD_VALUES {
        let cfg = write(dir.path(), "cfg.toml", text);
        let o = ctrvs(&["check-config", &cfg.to_string_lossy()]);
        let line = refused(&o, want);
        assert!(!line.contains("struct") && !line.contains("i128"), "{line}");
    }
}

/// Row 6: the commands that panicked now refuse the config (exit 2).
#[test]
fn sim_and_hw_jog_refuse_the_values_that_panicked_them() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let noise = write(dir.path(), "noise.toml", "[plant]\nnoise_px = 1e308\n");
    let o = ctrvs(&[
        "--config",
        &noise.to_string_lossy(),
        "sim",
        "--study",
        "noise",
        "--runs",
        "1",
        "--geometry-only",
    ]);
    refused(&o, "plant.noise_px: must be between 0 and 100, got 1e308");

    let slow = write(
        dir.path(),
        "slow.toml",
        "[motors]\nstep_duration_s = 1e18\n",
    );
    let o = ctrvs(&["--config", &slow.to_string_lossy(), "hw", "jog", "q1", "1"]);
    refused(
        &o,
        "motors.step_duration_s: must be between 0.001 and 10, got 1e18",
    );
}

/// Row 6: `--timeout-s 1e20` panicked `hw home`; clap now bounds it.
#[test]
fn hw_home_timeout_is_bounded_by_its_parser() {
    for bad in ["1e20", "0", "-5", "nan", "inf"] {
        let o = ctrvs(&["hw", "home", "--timeout-s", bad]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{bad}: {stderr}");
        let first = stderr.lines().next().unwrap_or_default();
        assert!(
            first.contains("--timeout-s") && first.contains("expected seconds between 1 and 3600"),
            "{bad}: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
}

/// Row 9: devices as configs were read until memory ran out, or hung.
#[test]
fn device_files_as_configs_are_refused_in_one_line() {
    let o = ctrvs(&["check-config", "/dev/zero"]);
    refused(&o, "/dev/zero: not a regular file");
    let o = ctrvs(&["--config", "/dev/urandom", "keys"]);
    refused(&o, "/dev/urandom: not a regular file");
}

/// A config whose keymap is missing or has no STOP passed check-config,
/// then the console refused to start.
#[test]
fn check_config_loads_the_keymap_the_config_names() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let missing = dir.path().join("no-such-keymap.toml");
    let cfg = write(
        dir.path(),
        "missing.toml",
        &format!("[console]\nkeymap = {:?}\n", missing.to_string_lossy()),
    );
    let o = ctrvs(&["check-config", &cfg.to_string_lossy()]);
    refused(&o, "missing.toml:2: console.keymap: ");

    let no_stop = write(
        dir.path(),
        "no_stop.toml",
        "global = [\n  { key = \"space\", action = \"none\" },\n]\n",
    );
    let cfg = write(
        dir.path(),
        "nostop.toml",
        &format!("[console]\nkeymap = {:?}\n", no_stop.to_string_lossy()),
    );
    let o = ctrvs(&["check-config", &cfg.to_string_lossy()]);
    refused(&o, "no key is bound to \"stop\"");

    let o = ctrvs(&["check-config", "config/default.toml"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
