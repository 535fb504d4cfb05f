//! Runs scripts/smoke_tmux.sh against the binary cargo just built: the real
//! console in a real (tmux) terminal. Fails when tmux is missing:
//! `scripts/setup.sh` (and so `.ci/run`) installs it.

use std::process::Command;
use std::sync::Mutex;

/// The scripts start consoles in debug builds; one at a time, so that two
/// never compete for the two cores and their timeouts.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

#[test]
fn real_binary_in_tmux_starts_stopped_takes_keys_quits_and_restores_the_terminal() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let have_tmux = Command::new("tmux")
        .arg("-V")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        have_tmux,
        "tmux is not installed: scripts/setup.sh installs it (CI runs it first)"
    );
    let out = Command::new("bash")
        .arg("scripts/smoke_tmux.sh")
        .env("CTRVS_BIN", env!("CARGO_BIN_EXE_ctrvs"))
        .output()
        .expect("run the smoke script");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{text}");
    assert!(out.status.success(), "smoke test failed:\n{text}");
    assert!(text.contains("smoke: PASS"));
}

/// Issue #9 rows 1-4 on the real binary: an odd STOP key, pasted text,
/// and each worker failing (scripts/bad_input_tmux.sh says what it checks).
#[test]
fn real_binary_in_tmux_survives_hostile_keys_pastes_and_worker_failures() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let out = Command::new("bash")
        .arg("scripts/bad_input_tmux.sh")
        .env("CTRVS_BIN", env!("CARGO_BIN_EXE_ctrvs"))
        .output()
        .expect("run the bad-input script (needs tmux: scripts/setup.sh installs it)");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{text}");
    assert!(out.status.success(), "bad-input test failed:\n{text}");
    assert!(text.contains("bad-input: PASS"));
}
