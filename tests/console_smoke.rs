//! Runs the scripts that drive the binary cargo just built in real
//! terminals (scripts/smoke_tmux.sh and bad_input_tmux.sh in tmux,
//! scripts/mosh_tmux.sh behind mosh). Fails when tmux or mosh is missing:
//! `scripts/setup.sh` (and so `.ci/run`) installs them.

use std::process::Command;
use std::sync::Mutex;

/// The scripts start consoles in debug builds; one at a time, so that two
/// never compete for the two cores and their timeouts.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Runs one of the scripts that drive the real binary in a real terminal,
/// prints what it said, and fails unless it ends with `PASS_LINE`. A
/// script without its terminal program (tmux, mosh) says which one is
/// missing and fails.
fn run_terminal_script(script: &str, pass_line: &str) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let out = Command::new("bash")
        .arg(script)
        .env("CTRVS_BIN", env!("CARGO_BIN_EXE_ctrvs"))
        .output()
        .unwrap_or_else(|e| panic!("run {script}: {e}"));
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{text}");
    assert!(out.status.success(), "{script} failed:\n{text}");
    assert!(text.contains(pass_line), "{script} did not pass:\n{text}");
}

#[test]
fn real_binary_in_tmux_starts_stopped_takes_keys_quits_and_restores_the_terminal() {
    run_terminal_script("scripts/smoke_tmux.sh", "smoke: PASS");
}

/// Issue #9 rows 1-4 on the real binary: an odd STOP key, pasted text,
/// and each worker failing (scripts/bad_input_tmux.sh says what it checks).
#[test]
fn real_binary_in_tmux_survives_hostile_keys_pastes_and_worker_failures() {
    run_terminal_script("scripts/bad_input_tmux.sh", "bad-input: PASS");
}

/// The real binary behind mosh, whose terminal emulator is not ours: it
/// starts, takes keys and STOPs, and quitting mosh while armed stops the
/// motors (scripts/mosh_tmux.sh; needs mosh, which scripts/setup.sh installs).
#[test]
fn real_binary_behind_mosh_takes_keys_stops_and_stops_the_motors_when_mosh_quits() {
    run_terminal_script("scripts/mosh_tmux.sh", "mosh: PASS");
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

#[cfg(unix)]
#[allow(dead_code)] // this binary uses the fake controller for one test
#[path = "it/fake_grbl.rs"]
mod fake_grbl;

/// Invariant 8 with the real console as the holder of the port: the
/// console runs in tmux on the fake GRBL controller (a pty opened by path,
/// exclusively), jogs, and `ctrvs-stop` from outside ends the jog on the
/// wire and the console with 143, its terminal restored. Until 2026-12-24
/// `ctrvs-stop` failed there with "Unable to acquire exclusive lock" and
/// the jog went on (seen on grbl-sim).
#[cfg(unix)]
#[test]
fn invariant_8_ctrvs_stop_from_outside_ends_a_jogging_console_on_the_wire() {
    use std::time::{Duration, Instant};
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let (master, slave) = serialport::TTYPort::pair().expect("pty");
    let port = serialport::SerialPort::name(&slave).expect("pty name");
    drop(slave);
    // Slow axes: a coarse jog of q1 takes seconds.
    let knobs = fake_grbl::Knobs {
        rates: [30.0, 30.0, 600.0],
        ..fake_grbl::Knobs::default()
    };
    let fake = fake_grbl::FakeGrbl::on(master, knobs, false);
    let dir = tempfile::tempdir().expect("tempdir");
    let config = dir.path().join("console.toml");
    let exit_file = dir.path().join("exit");
    std::fs::write(
        &config,
        format!(
            r#"[camera]
source = "sim"

[motors]
driver = "grbl"
port = "{port}"
joint_at_zero = [50.0, 50.0, 0.0]

[motors.grbl]
steps_per_unit = [400.0, 400.0, 509.3]
max_rate_per_min = [30.0, 30.0, 600.0]
stop_confirm_ms = 1000

[record]
dir = "{}"
"#,
            dir.path().join("runs").display()
        ),
    )
    .expect("config");
    let socket = format!("ctrvs-invariant-8-{}", std::process::id());
    let tmux = |args: &[&str]| {
        Command::new("tmux")
            .args(["-L", &socket])
            .args(args)
            .output()
            .expect("tmux (scripts/setup.sh installs it)")
    };
    let screen =
        || String::from_utf8_lossy(&tmux(&["capture-pane", "-p", "-t", "c"]).stdout).into_owned();
    let wait_for = |what: &dyn Fn() -> bool, why: &str| {
        let end = Instant::now() + Duration::from_secs(30);
        while !what() {
            assert!(Instant::now() < end, "{why}; screen:\n{}", screen());
            std::thread::sleep(Duration::from_millis(50));
        }
    };
    let command = format!(
        "{} --config {}; echo $? > {}",
        env!("CARGO_BIN_EXE_ctrvs"),
        config.display(),
        exit_file.display()
    );
    let started = tmux(&[
        "new-session",
        "-d",
        "-s",
        "c",
        "-x",
        "120",
        "-y",
        "40",
        &command,
    ]);
    assert!(started.status.success(), "{started:?}");
    wait_for(
        &|| screen().contains("STOPPED"),
        "the console never showed STOPPED",
    );
    for key in ["R", "y", "a"] {
        tmux(&["send-keys", "-t", "c", key]);
        std::thread::sleep(Duration::from_millis(300));
    }
    wait_for(&|| screen().contains(" IDLE "), "the console did not arm");
    tmux(&["send-keys", "-t", "c", "Tab"]);
    std::thread::sleep(Duration::from_millis(300));
    tmux(&["send-keys", "-t", "c", "2"]);
    wait_for(
        &|| !fake.jog_lines().is_empty(),
        "the jog never reached the controller",
    );
    let before = fake.realtime_len();

    let stop = Command::new(env!("CARGO_BIN_EXE_ctrvs-stop"))
        .arg("--config")
        .arg(&config)
        .output()
        .expect("ctrvs-stop");
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&stop.stdout),
        String::from_utf8_lossy(&stop.stderr)
    );
    wait_for(&|| exit_file.exists(), "the console did not end");
    let exit = std::fs::read_to_string(&exit_file).unwrap_or_default();
    tmux(&["kill-server"]);
    assert!(stop.status.success(), "{said}");
    assert!(said.contains("held by ctrvs (pid"), "{said}");
    assert!(said.contains("stop confirmed"), "{said}");
    assert_eq!(exit.trim(), "143", "the console's exit code");
    assert_eq!(
        fake.realtime_at(before).map(|r| r.0),
        Some(0x85),
        "the console's own jog cancel comes first"
    );
    let run_logs: Vec<String> = std::fs::read_dir(dir.path().join("runs"))
        .expect("runs")
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".csv"))
        .map(|e| std::fs::read_to_string(e.path()).unwrap_or_default())
        .collect();
    assert!(
        run_logs.iter().any(|l| l.contains("STOP: signal: SIGTERM")),
        "the run log keeps why: {run_logs:?}"
    );
}
