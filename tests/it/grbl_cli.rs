//! `ctrvs hw ...` as an operator runs it, against the fake controller on a
//! pty (opened by path, like /dev/ttyUSB0), and with the mock driver.

#![cfg(unix)]

use std::path::Path;
use std::process::{Command, Output};
use std::time::Duration;

use crate::fake_grbl::{FakeGrbl, Knobs};
use serialport::SerialPort;

fn ctrvs(config: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ctrvs"))
        .arg("--config")
        .arg(config)
        .arg("hw")
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{e}"))
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn bench(dir: &Path, port: &str) -> std::path::PathBuf {
    let path = dir.join("bench.toml");
    let toml = format!(
        r#"[motors]
driver = "grbl"
port = "{port}"

[motors.grbl]
z_units_per_rad = 57.29577951308232
steps_per_unit = [400.0, 400.0, 8.889]
max_rate_per_min = [6000.0, 6000.0, 600.0]
poll_hz = 50.0
banner_timeout_ms = 300
reply_timeout_ms = 1000
stop_confirm_ms = 500

[safety]
link_timeout_ms = 1000
"#
    );
    std::fs::write(&path, toml).unwrap_or_else(|e| panic!("{e}"));
    path
}

#[test]
fn hw_status_jog_stop_unlock_drive_the_fake_controller_by_path() {
    let (master, slave) = serialport::TTYPort::pair().unwrap_or_else(|e| panic!("{e}"));
    let port = slave.name().unwrap_or_else(|| panic!("pty without a name"));
    drop(slave); // the CLI opens it by path, exclusively
    let knobs = Knobs {
        steps: [400.0, 400.0, 8.889],
        ..Knobs::default()
    };
    let fake = FakeGrbl::on(master, knobs, false);
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let config = bench(dir.path(), &port);

    let o = ctrvs(&config, &["status", "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value =
        serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&o)));
    assert_eq!(v["state"], "idle", "{v}");
    assert_eq!(v["q"], serde_json::json!([50.0, 50.0, 0.0]), "{v}");
    assert!(
        v["raw"].as_str().is_some_and(|r| r.starts_with("<Idle|")),
        "{v}"
    );

    let o = ctrvs(&config, &["jog", "q1", "2"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("q1 52.000 mm"), "{}", text(&o));

    let o = ctrvs(&config, &["jog", "q3", "-10"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("q3 -10.00 deg"), "{}", text(&o));

    let jogs_before = fake.jog_lines().len();
    let o = ctrvs(&config, &["jog", "q1", "500"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("outside its limits"), "{}", text(&o));
    let jogs_after = fake.jog_lines().len();
    assert_eq!(jogs_before, jogs_after, "a refused jog must send nothing");

    // A real controller answers the last polls of the session before within
    // milliseconds, with one report; this fake answers each poll, and when
    // the other tests starve it, after the next session has sent its
    // STOP. One such report is taken care of
    // (`hw_stop_is_not_confirmed_by_the_answer_to_an_earlier_poll`); let it
    // finish the earlier session before a STOP that asserts on the rest.
    std::thread::sleep(std::time::Duration::from_millis(300));
    let before = fake.realtime_len();
    let t0 = std::time::Instant::now();
    let o = ctrvs(&config, &["stop"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("stop confirmed"), "{}", text(&o));
    // The handshake ran after the hold was reset away, so `$$` was accepted.
    assert!(!text(&o).contains("error:8"), "{}", text(&o));
    let rt: Vec<u8> = fake.seen().realtime.iter().map(|r| r.0).collect();
    assert!(rt.starts_with(&[0x85, b'!']), "{rt:?}");
    // Measured, not asserted: includes process start, config load, port open.
    if let Some((_, at)) = fake.realtime_at(before) {
        eprintln!(
            "`ctrvs hw stop` spawn -> first byte at the peer: {:.2} ms",
            at.saturating_duration_since(t0).as_secs_f64() * 1e3
        );
    }

    // The lean stop binary: same effect, a fraction of the start-up time.
    let before = fake.realtime_len();
    let t0 = std::time::Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_ctrvs-stop"))
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("stop confirmed"), "{}", text(&o));
    if let Some((_, at)) = fake.realtime_at(before) {
        eprintln!(
            "`ctrvs-stop` spawn -> first byte at the peer: {:.2} ms",
            at.saturating_duration_since(t0).as_secs_f64() * 1e3
        );
    }

    let o = ctrvs(&config, &["unlock"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(fake.seen().lines.iter().any(|l| l == "$X"));
}

/// A controller that acts on the soft reset after the hold only 500 ms
/// late (a busy or starved one) answers the polls of those 500 ms still in
/// Hold:0. Those reports must not confirm the STOP: `ctrvs hw stop` once
/// did, went on to its handshake while the controller still held, and
/// `$$` was refused with error:8 (seen once in CI, under load).
#[test]
fn hw_stop_is_confirmed_only_once_the_reset_after_the_hold_took_effect() {
    stop_ends_idle_after_the_reset(Knobs {
        reset_lag: std::time::Duration::from_millis(500),
        ..Knobs::default()
    });
}

/// A report that answers a poll of an earlier session (here: `Idle`,
/// delivered only after this session's STOP bytes went out, from a busy
/// controller) must not confirm the STOP. It did: `ctrvs hw stop` then
/// skipped the reset after the hold, and its handshake found the
/// controller still holding (`$$` refused with error:8; CI failed so,
/// twice, with the fake starved under load). Now two reports in a row
/// without motion confirm a STOP without a reset.
#[test]
fn hw_stop_is_not_confirmed_by_the_answer_to_an_earlier_poll() {
    stop_ends_idle_after_the_reset(Knobs {
        earlier_poll_stall: std::time::Duration::from_millis(50),
        ..Knobs::default()
    });
}

/// `ctrvs hw stop` on a fake with `knobs` (and the bench's steps per
/// unit) confirms the STOP only after the reset out of the hold: no `$$`
/// refused in a hold, the controller idle at the end.
fn stop_ends_idle_after_the_reset(knobs: Knobs) {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let knobs = Knobs {
        steps: [400.0, 400.0, 8.889],
        ..knobs
    };
    let (fake, config) = fake_bench(knobs, dir.path());
    let o = ctrvs(&config, &["stop"]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("stop confirmed"), "{t}");
    assert!(!t.contains("error:8"), "confirmed before the reset: {t}");
    assert!(t.contains(": idle"), "{t}");
    assert!(fake.seen().realtime.iter().any(|r| r.0 == 0x18), "no reset");
}

/// A fake controller opened by path, with `knobs`; returns it and the config.
fn fake_bench(knobs: Knobs, dir: &Path) -> (FakeGrbl, std::path::PathBuf) {
    let (master, slave) = serialport::TTYPort::pair().unwrap_or_else(|e| panic!("{e}"));
    let port = slave.name().unwrap_or_else(|| panic!("pty without a name"));
    drop(slave); // the CLI opens it by path, exclusively
    let fake = FakeGrbl::on(master, knobs, false);
    let config = bench(dir, &port);
    (fake, config)
}

/// Issue #9 row 7: a controller reporting `$110=0`, `$111=-5` or `nan`
/// used to make `hw jog` send nothing and exit 0; now the connect fails
/// with one line naming the setting, exit 1.
#[test]
fn hw_jog_refuses_a_controller_whose_settings_forbid_motion() {
    for (raw, shown) in [
        ("$110=0", "$110=0"),
        ("$111=-5", "$111=-5"),
        ("$110=nan", "$110=NaN"),
    ] {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let knobs = Knobs {
            steps: [400.0, 400.0, 8.889],
            raw_settings: vec![raw.to_string()],
            ..Knobs::default()
        };
        let (fake, config) = fake_bench(knobs, dir.path());
        let o = ctrvs(&config, &["jog", "q1", "1"]);
        let t = text(&o);
        assert_eq!(o.status.code(), Some(1), "{raw}: {t}");
        assert!(
            t.contains(shown) && t.contains("no motion is possible"),
            "{raw}: {t}"
        );
        assert_eq!(t.lines().count(), 1, "{raw}: one readable line: {t}");
        assert_eq!(fake.jog_lines().len(), 0, "{raw}");
    }
}

/// Issue #9 item 8: a jog that sends nothing (here: below GRBL's 0.0001 mm
/// resolution) is exit 1 with the reason, not a success.
#[test]
fn hw_jog_that_sends_nothing_exits_1() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let knobs = Knobs {
        steps: [400.0, 400.0, 8.889],
        ..Knobs::default()
    };
    let (fake, config) = fake_bench(knobs, dir.path());
    let o = ctrvs(&config, &["jog", "q1", "0.00001"]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    // Connect notes (build info) come first; the reason is the last line.
    let last = t.lines().last().unwrap_or_default();
    assert!(last.contains("sent no motion for q1"), "{t}");
    assert_eq!(fake.jog_lines().len(), 0);
}

/// Found on grbl-sim (2026-12-24): a jog line carries 4 decimals, so a jog
/// of 0.33333 mm, or of 5 deg with Z in radians (0.0873 of 0.087266 rad),
/// moved the joint and then exited 1 saying it "sent no motion" for the
/// remainder no line can carry. Such a jog is done: one line, exit 0.
#[test]
fn hw_jog_ends_when_what_is_left_is_below_the_line_resolution() {
    for (z_units_per_rad, z_steps, joint, delta, line) in [
        ("57.29577951308232", 8.889, "q1", "0.33333", "X0.3333"),
        ("1.0", 509.3, "q3", "-5", "Z-0.0873"),
    ] {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let knobs = Knobs {
            steps: [400.0, 400.0, z_steps],
            ..Knobs::default()
        };
        let (fake, config) = fake_bench(knobs, dir.path());
        let toml = std::fs::read_to_string(&config).unwrap_or_default();
        let toml = toml
            .replace("57.29577951308232", z_units_per_rad)
            .replace("8.889]", &format!("{z_steps}]"));
        std::fs::write(&config, toml).unwrap_or_else(|e| panic!("{e}"));
        let o = ctrvs(&config, &["jog", joint, delta]);
        let t = text(&o);
        assert!(o.status.success(), "{joint} {delta}: {t}");
        let jogs = fake.jog_lines();
        assert_eq!(jogs.len(), 1, "{jogs:?}");
        assert!(jogs[0].contains(line), "{jogs:?}");
    }
}

#[test]
fn hw_commands_fail_readably_when_the_port_is_missing() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let config = bench(dir.path(), "/dev/ctrvs-no-such-port");
    let o = ctrvs(&config, &["status"]);
    assert_eq!(o.status.code(), Some(1));
    let t = text(&o);
    assert!(t.contains("cannot open /dev/ctrvs-no-such-port"), "{t}");
    assert_eq!(t.lines().count(), 1, "one readable line: {t}");
}

#[test]
fn hw_works_with_the_mock_driver() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let config = dir.path().join("mock.toml");
    std::fs::write(&config, "[motors]\ndriver = \"mock\"\n").unwrap_or_else(|e| panic!("{e}"));
    let o = ctrvs(&config, &["jog", "q2", "-3.5"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("q2 46.500 mm"), "{}", text(&o));
    let o = ctrvs(&config, &["status", "--json"]);
    let v: serde_json::Value =
        serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&o)));
    assert_eq!(v["driver"], "mock");
    assert!(ctrvs(&config, &["stop"]).status.success());
    assert!(ctrvs(&config, &["unlock"]).status.success());
}

/// Ctrl-C, a kill and a hung-up terminal (an SSH session gone) each stop
/// the jog on the wire and exit with 128 + the signal. Until 2026-12-24
/// only Ctrl-C did: on SIGTERM or SIGHUP the process died and the
/// controller finished its step (on grbl-sim 1 mm more).
#[test]
fn invariant_2_a_signal_during_hw_jog_sends_stop() {
    for (signal, code) in [("INT", 130), ("TERM", 143), ("HUP", 129)] {
        let (master, slave) = serialport::TTYPort::pair().unwrap_or_else(|e| panic!("{e}"));
        let port = slave.name().unwrap_or_default();
        drop(slave);
        let fake = FakeGrbl::on(master, Knobs::default(), false);
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let config = bench(dir.path(), &port);
        let mut text_cfg = std::fs::read_to_string(&config).unwrap_or_default();
        // One slow step: 2 mm over 5 s.
        text_cfg = text_cfg.replace("port = ", "step_duration_s = 5.0\nport = ");
        std::fs::write(&config, text_cfg).unwrap_or_else(|e| panic!("{e}"));
        let child = Command::new(env!("CARGO_BIN_EXE_ctrvs"))
            .arg("--config")
            .arg(&config)
            .args(["hw", "jog", "q1", "2"])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("{e}"));
        let end = std::time::Instant::now() + std::time::Duration::from_secs(10);
        while fake.jog_lines().is_empty() {
            assert!(std::time::Instant::now() < end, "the jog never started");
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        let before = fake.realtime_len();
        let killed = Command::new("kill")
            .args([format!("-{signal}"), child.id().to_string()])
            .status()
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(killed.success());
        let out = child.wait_with_output().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(out.status.code(), Some(code), "SIG{signal}: {}", text(&out));
        assert!(
            text(&out).contains(&format!("SIG{signal}: STOP sent")),
            "{}",
            text(&out)
        );
        // The peer reads on its own schedule: give it a bounded moment.
        let end = std::time::Instant::now() + std::time::Duration::from_secs(2);
        while fake.realtime_len() == before && std::time::Instant::now() < end {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert_eq!(
            fake.realtime_at(before).map(|r| r.0),
            Some(0x85),
            "SIG{signal}: no jog cancel"
        );
    }
}

fn homing_for(duration: std::time::Duration, fails: Option<u8>) -> Knobs {
    Knobs {
        homing: true,
        homing_duration: duration,
        homing_fails: fails,
        ..Knobs::default()
    }
}

/// GRBL answers no `?` while it homes: a cycle longer than the link's
/// silence timeout (1 s here) is not a dead link. Until 2026-12-24 `hw
/// home` failed on grbl-sim after 500 ms ("silent ... no answer to `?`").
#[test]
fn hw_home_waits_out_a_cycle_that_answers_no_status_polls() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let (_fake, config) = fake_bench(homing_for(Duration::from_secs(2), None), dir.path());
    let o = ctrvs(&config, &["home", "--timeout-s", "30"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains(": idle"), "{}", text(&o));
}

/// A cycle that ends in an alarm (GRBL: `ALARM:9`, then `ok`) has not
/// homed: exit 1, and the position stays unknown. Until 2026-12-24 it
/// exited 0 (on grbl-sim, with its limit pins always active: ALARM:8).
#[test]
fn hw_home_reports_a_cycle_that_ends_in_an_alarm() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let knobs = homing_for(Duration::from_millis(200), Some(9));
    let (_fake, config) = fake_bench(knobs, dir.path());
    let o = ctrvs(&config, &["home", "--timeout-s", "30"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("homing failed: ALARM:9"), "{}", text(&o));
    assert!(text(&o).contains("position stays unknown"), "{}", text(&o));
}

/// Ctrl-C while homing: the cycle obeys only a soft reset, so that is the
/// STOP (a jog cancel left grbl-sim seeking 150 mm to the cycle's end).
#[test]
fn invariant_2_ctrl_c_during_hw_home_resets_the_cycle() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let (fake, config) = fake_bench(homing_for(Duration::from_secs(20), None), dir.path());
    let child = Command::new(env!("CARGO_BIN_EXE_ctrvs"))
        .arg("--config")
        .arg(&config)
        .args(["hw", "home", "--timeout-s", "60"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{e}"));
    let end = std::time::Instant::now() + Duration::from_secs(10);
    while !fake.seen().lines.iter().any(|l| l == "$H") {
        assert!(std::time::Instant::now() < end, "the cycle never started");
        std::thread::sleep(Duration::from_millis(10));
    }
    let before = fake.realtime_len();
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(killed.success());
    let out = child.wait_with_output().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.status.code(), Some(130), "{}", text(&out));
    assert!(text(&out).contains("SIGINT: stopped"), "{}", text(&out));
    assert_eq!(
        fake.realtime_at(before).map(|r| r.0),
        Some(0x18),
        "the STOP during homing was not a soft reset"
    );
}

/// `ctrvs hw jog q1 2` as one slow 5 s step on `fake`, started and moving:
/// a process holding the port, as the console does.
fn slow_jog_holding_the_port(fake: &FakeGrbl, config: &Path) -> std::process::Child {
    let mut text_cfg = std::fs::read_to_string(config).unwrap_or_default();
    text_cfg = text_cfg.replace("port = ", "step_duration_s = 5.0\nport = ");
    std::fs::write(config, text_cfg).unwrap_or_else(|e| panic!("{e}"));
    let child = Command::new(env!("CARGO_BIN_EXE_ctrvs"))
        .arg("--config")
        .arg(config)
        .args(["hw", "jog", "q1", "2"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{e}"));
    let end = std::time::Instant::now() + Duration::from_secs(10);
    while fake.jog_lines().is_empty() {
        assert!(std::time::Instant::now() < end, "the jog never started");
        std::thread::sleep(Duration::from_millis(10));
    }
    child
}

fn ctrvs_stop(config: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ctrvs-stop"))
        .arg("--config")
        .arg(config)
        .output()
        .unwrap_or_else(|e| panic!("{e}"))
}

/// The E-stop binary for a foot pedal, run while another ctrvs process
/// holds the port (exclusively): it ends that process by SIGTERM, which
/// stops its motors, then opens the port and confirms the stop itself.
/// Until 2026-12-24 it failed with "Unable to acquire exclusive lock" and
/// the jog went on (on grbl-sim, with the console jogging).
#[test]
fn invariant_8_ctrvs_stop_reaches_the_motors_while_another_ctrvs_holds_the_port() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let (fake, config) = fake_bench(Knobs::default(), dir.path());
    let jog = slow_jog_holding_the_port(&fake, &config);
    let holder = jog.id();
    let before = fake.realtime_len();

    let t0 = std::time::Instant::now();
    let o = ctrvs_stop(&config);
    // Measured, not asserted: process start, the lock table, the signal.
    if let Some((_, at)) = fake.realtime_at(before) {
        eprintln!(
            "`ctrvs-stop` spawn -> the holder's jog cancel at the peer: {:.2} ms",
            at.saturating_duration_since(t0).as_secs_f64() * 1e3
        );
    }
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("stop confirmed"), "{}", text(&o));
    assert!(
        text(&o).contains(&format!("held by ctrvs (pid {holder}): sent SIGTERM")),
        "{}",
        text(&o)
    );
    let out = jog.wait_with_output().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.status.code(), Some(143), "{}", text(&out));
    assert!(text(&out).contains("SIGTERM: STOP sent"), "{}", text(&out));
    assert_eq!(
        fake.realtime_at(before).map(|r| r.0),
        Some(0x85),
        "the holder's own STOP is the first byte after the request"
    );
}

/// A holder that cannot act on SIGTERM (here stopped by SIGSTOP, as a hung
/// or debugged process) is killed after `HOLDER_EXIT_WAIT`, and the stop
/// is sent and confirmed without it.
#[test]
fn invariant_8_ctrvs_stop_kills_a_hung_holder_and_stops_the_motors_itself() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let (fake, config) = fake_bench(Knobs::default(), dir.path());
    let jog = slow_jog_holding_the_port(&fake, &config);
    let holder = jog.id();
    let frozen = Command::new("kill")
        .args(["-STOP", &holder.to_string()])
        .status()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(frozen.success());
    let before = fake.realtime_len();

    let o = ctrvs_stop(&config);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("stop confirmed"), "{}", text(&o));
    assert!(
        text(&o).contains(&format!("ctrvs (pid {holder}) did not end within")),
        "{}",
        text(&o)
    );
    let out = jog.wait_with_output().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.status.code(), None, "killed by a signal: {out:?}");
    let sent: Vec<u8> = fake.seen().realtime[before..].iter().map(|r| r.0).collect();
    assert!(sent.starts_with(&[0x85, b'!']), "{sent:?}");
}

/// Another program holding the port (a serial terminal, `flock`) is not
/// signalled: the stop says who holds it and exits 1, and that program
/// runs on. `hw status` names the holder too.
#[test]
fn invariant_8_ctrvs_stop_leaves_another_program_alone_and_names_it() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let (_fake, config) = fake_bench(Knobs::default(), dir.path());
    let port = std::fs::read_to_string(&config)
        .unwrap_or_default()
        .lines()
        .find_map(|l| {
            l.strip_prefix("port = \"")?
                .strip_suffix('"')
                .map(str::to_owned)
        })
        .unwrap_or_else(|| panic!("no port in the bench config"));
    // `-o`: the lock stays with flock, so that killing it frees the port.
    let mut other = Command::new("flock")
        .args(["-o", port.as_str(), "sleep", "30"])
        .spawn()
        .unwrap_or_else(|e| panic!("flock(1): {e}"));
    let held = format!("held by flock (pid {})", other.id());
    let end = std::time::Instant::now() + Duration::from_secs(5);
    let status = loop {
        let o = ctrvs(&config, &["status"]);
        if text(&o).contains(&held) || std::time::Instant::now() > end {
            break o;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.status.code(), Some(1), "{}", text(&status));
    assert!(text(&status).contains(&held), "{}", text(&status));
    assert!(!text(&status).contains("ctrvs-stop"), "{}", text(&status));

    let o = ctrvs_stop(&config);
    let still_running = other.try_wait().ok().flatten().is_none();
    let _ = other.kill();
    let _ = other.wait();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        text(&o).contains(&format!("STOP not sent: {port} is {held}")),
        "{}",
        text(&o)
    );
    assert!(still_running, "flock was signalled");
}

/// An E-stop never reports a stop it did not make: with the mock driver
/// (the default config) there is no controller outside the consoles, and
/// `ctrvs-stop` said "stop confirmed" while a mock console went on.
#[test]
fn ctrvs_stop_with_the_mock_driver_says_it_stopped_nothing() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let config = dir.path().join("mock.toml");
    std::fs::write(&config, "[motors]\ndriver = \"mock\"\n").unwrap_or_else(|e| panic!("{e}"));
    let o = ctrvs_stop(&config);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(!text(&o).contains("stop confirmed"), "{}", text(&o));
    assert!(text(&o).contains("mock rig"), "{}", text(&o));
    assert_eq!(text(&o).lines().count(), 1, "{}", text(&o));
}
