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

/// Invariant 5 for threads the runtime does not start itself, such as the
/// grbl driver's link thread (`ctrvs-link`): the console's panic hook
/// reports their panic to the runtime's supervisor, which trips the STOP
/// and ends the console loop (exit 70).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_5_a_panic_on_a_driver_thread_latches_stop_and_ends_the_console() {
    use ctrvs::commands::console::{EXIT_PANIC, exit_code, install_panic_hook, report_panics_to};
    use ctrvs::config::Config;
    use ctrvs::hw::MockRig;
    use ctrvs::hw::mock::MotorEventKind;
    use ctrvs::keymap::Keymap;
    use ctrvs::runtime::{RigParts, Runtime, SharedLog, SimFrames};
    use ctrvs::tui::event::{Console, Exit};
    use ctrvs::tui::ui::Theme;

    let config = Config::default();
    let rig = MockRig::new(&config);
    let runtime = Runtime::start(
        &config,
        RigParts::build(&config, &rig, SimFrames::GeometryOnly).expect("rig"),
        SharedLog::none(),
    )
    .expect("runtime");
    report_panics_to(runtime.workers());
    install_panic_hook();
    let keymap = Keymap::default_keymap().expect("keymap");
    let mut console = Console::new(&config, keymap, runtime, Theme::PLAIN);
    std::thread::Builder::new()
        .name("ctrvs-link".into())
        .spawn(|| panic!("injected link fault"))
        .expect("spawn");
    let (_sig_tx, sig_rx) = tokio::sync::mpsc::channel(1);
    let mut terminal =
        ratatui::Terminal::new(ratatui::backend::TestBackend::new(80, 24)).expect("terminal");
    let exit = tokio::time::timeout(
        std::time::Duration::from_secs(60),
        console.run(&mut terminal, futures::stream::pending(), sig_rx),
    )
    .await
    .expect("the console ended by itself");
    let Exit::WorkerFailed(reason) = &exit else {
        panic!("ended with {exit:?}");
    };
    assert!(
        reason.starts_with("worker link panicked: injected link fault"),
        "{reason}"
    );
    assert_eq!(exit_code(&exit), EXIT_PANIC);
    assert!(console.runtime.latch.is_stopped());
    assert!(
        rig.events().iter().any(|e| e.kind == MotorEventKind::Stop),
        "no stop reached the motors"
    );
}
