//! Opt-in: the driver against a real GRBL 1.1 controller (or grbl-sim on a
//! pty, see docs/grbl.md). Ignored by default so it never counts as a pass;
//! run with
//!
//!   CTRVS_GRBL_PORT=/dev/ttyUSB0 [CTRVS_GRBL_CONFIG=config/grbl-bench.toml] \
//!     cargo test --test it grbl_real:: -- --ignored --nocapture
//!
//! `real_controller_jog_and_stop` moves q1 by +0.5 mm and back, and stops a
//! 5 mm jog midway: clear the workspace first. Run with `--ignored` but
//! without a controller, every test here fails and says which variable to
//! set: none of them can pass without testing something.
//!
//! The `hil_*` tests run the whole console (runtime, laws, detector) in
//! hardware-in-the-loop mode (config/grbl-sim.toml: real motors, simulated
//! tube and camera) against grbl-sim, the GRBL 1.1h firmware built for the
//! host (docs/grbl.md). Each starts its own simulator when
//! `CTRVS_GRBL_SIM=PATH/TO/grbl_sim.exe` is set (required by the link-loss
//! test, which kills it), else uses the one on `CTRVS_GRBL_PORT`:
//!
//!   CTRVS_GRBL_SIM=PATH/TO/grbl_sim.exe \
//!     cargo test --test it grbl_real:: -- --ignored --nocapture --test-threads=1

use std::path::Path;
use std::time::{Duration, Instant};

use ctrvs::config::{MotorDriver, load_config};
use ctrvs::hw::{AtJointLimit, GrblMotors, LimitedMotors, MotorState, Motors, move_and_wait};
use ctrvs::units::JointVector;

#[test]
#[ignore = "needs grbl-sim or a GRBL 1.1 controller: set CTRVS_GRBL_SIM or CTRVS_GRBL_PORT, run with --ignored"]
fn real_controller_jog_and_stop() {
    let ctl = Controller::get("real_controller", false);
    // The simulator has grbl-sim.toml's settings; a bench controller those
    // of CTRVS_GRBL_CONFIG (default grbl-bench.toml).
    let default = if ctl.pid_file.is_some() {
        "config/grbl-sim.toml"
    } else {
        "config/grbl-bench.toml"
    };
    let path = std::env::var("CTRVS_GRBL_CONFIG").unwrap_or_else(|_| default.into());
    let mut c = load_config(Path::new(&path)).unwrap_or_else(|e| panic!("{e}"));
    c.motors.driver = MotorDriver::Grbl;
    c.motors.port = ctl.port.clone();
    // Through the same limits decorator as the console: nothing leaves the
    // host outside the configured joint limits and max step.
    let grbl = GrblMotors::open(&c).unwrap_or_else(|e| panic!("connect: {e}"));
    let mut m = LimitedMotors::new(grbl, c.motors.step_limits(), AtJointLimit::Clamp);
    for n in m.notes() {
        eprintln!("note: {n}");
    }
    let s = m.poll().unwrap_or_else(|e| panic!("{e}"));
    eprintln!("status: {s:?} raw {:?}", m.raw_status());
    if s.state != MotorState::Idle || s.position_rad.is_none() {
        panic!("controller not idle with a known position ({s:?}); home or unlock first");
    }
    let map = c.joint_map();
    let poll = Duration::from_secs_f64(1.0 / c.motors.grbl.poll_hz);
    let timeout = Duration::from_secs(10);
    let start = s.position_rad.unwrap_or_default();

    // +0.5 mm on q1, then back: the position must follow.
    let dq = map.motor_delta(&JointVector::new(0.5, 0.0, 0.0));
    let (_, there) = move_and_wait(&mut m, &dq, poll, timeout).unwrap_or_else(|e| panic!("{e}"));
    let moved = map.joint_delta(&(there.position_rad.unwrap_or_default() - start));
    eprintln!("moved {moved:?} mm");
    assert!((moved[0] - 0.5).abs() < 0.01, "q1 moved {} mm", moved[0]);
    move_and_wait(&mut m, &-dq, poll, timeout).unwrap_or_else(|e| panic!("{e}"));

    // A 5 mm request (clamped to one max step, 2.55 mm on the bench) takes
    // longer than 100 ms: stop it midway.
    let long = map.motor_delta(&JointVector::new(5.0, 0.0, 0.0));
    m.start_move(&long).unwrap_or_else(|e| panic!("{e}"));
    std::thread::sleep(Duration::from_millis(100));
    let t0 = Instant::now();
    m.stop().unwrap_or_else(|e| panic!("{e}"));
    let g = m.driver_mut();
    g.wait_stop_confirmed(Duration::from_secs(3))
        .unwrap_or_else(|e| panic!("{e}"));
    eprintln!(
        "STOP call -> byte written {:?}; -> motion ended {:?}",
        g.last_stop_byte_at()
            .map(|t| t.saturating_duration_since(t0)),
        g.stop_confirmed_at()
            .map(|t| t.saturating_duration_since(t0))
    );
    let s = m.poll().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.state, MotorState::Idle);
    assert!(
        s.position_rad.is_some(),
        "a jog cancel must keep the position"
    );
    let back = s.position_rad.unwrap_or_default() - start;
    move_and_wait(&mut m, &-back, poll, timeout).unwrap_or_else(|e| panic!("{e}"));
}

/// `ctrvs hw jog` as an operator types it, by degrees and by fractions of a
/// millimetre that no jog line carries exactly (4 decimals): each must end
/// with exit 0 at its target. Until 2026-12-24 `hw jog q3 -5` with Z in
/// radians (grbl-sim.toml) moved the joint, then exited 1 "sent no motion".
#[test]
#[ignore = "needs grbl-sim or a GRBL 1.1 controller: set CTRVS_GRBL_SIM or CTRVS_GRBL_PORT, run with --ignored"]
fn real_controller_hw_jog_cli_ends_at_its_target() {
    let ctl = Controller::get("hw_jog_cli", false);
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let config = operator_config(&ctl, dir.path());
    let hw = |args: &[&str]| {
        let o = run_with(
            env!("CARGO_BIN_EXE_ctrvs"),
            &config,
            &[&["hw"], args].concat(),
        );
        assert!(o.status.success(), "hw {args:?}: {}", said(&o));
        said(&o)
    };
    let q = || hw_status_q(&config);
    let start = q();
    for (joint, index, delta, within) in [
        ("q3", 2, -5.0, 0.3), // grbl-sim: 250 steps per rad = 0.23 deg per step
        ("q3", 2, 5.0, 0.3),
        ("q1", 0, 0.33333, 0.005),
        ("q1", 0, -0.33333, 0.005),
    ] {
        let before = q();
        hw(&["jog", joint, &delta.to_string()]);
        let after = q();
        let moved = after[index] - before[index];
        assert!(
            (moved - delta).abs() <= within,
            "{joint} {delta}: moved {moved} ({before:?} -> {after:?})"
        );
    }
    let end = q();
    for i in 0..3 {
        assert!((end[i] - start[i]).abs() <= 0.3, "{start:?} -> {end:?}");
    }
}

/// Invariant 8 on real firmware: `ctrvs-stop` run while `ctrvs hw jog`
/// holds the port ends that process (which stops its jog) and confirms the
/// stop itself; the controller then stands still. Needs q1 at 45 mm or
/// more (a fresh grbl-sim starts at 50). Until 2026-12-24 it
/// failed with "Unable to acquire exclusive lock" and the jog went on.
#[test]
#[ignore = "needs grbl-sim or a GRBL 1.1 controller: set CTRVS_GRBL_SIM or CTRVS_GRBL_PORT, run with --ignored"]
fn real_controller_ctrvs_stop_ends_a_jog_that_holds_the_port() {
    let ctl = Controller::get("ctrvs_stop_held", false);
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let config = operator_config(&ctl, dir.path());
    let q1 = || hw_status_q(&config)[0];
    let before = q1();
    // A connection after the first waits out the banner the controller
    // does not send again: time one.
    let connecting = Instant::now();
    assert_eq!(q1(), before);
    let connect = connecting.elapsed();
    // 25 mm at grbl-sim's 500 mm/min: 3 s of motion, towards q_min (20 mm).
    let jog = std::process::Command::new(env!("CARGO_BIN_EXE_ctrvs"))
        .arg("--config")
        .arg(&config)
        .args(["hw", "jog", "q1", "-25"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{e}"));
    // Past the connection (as long as that `hw status` took),
    // into the motion. (A SIGTERM before then ends the process before it
    // sent anything.)
    std::thread::sleep(connect + Duration::from_millis(1000));
    let stop = run_with(env!("CARGO_BIN_EXE_ctrvs-stop"), &config, &[]);
    let jogged = jog.wait_with_output().unwrap_or_else(|e| panic!("{e}"));
    assert!(stop.status.success(), "{}", said(&stop));
    assert!(said(&stop).contains("stop confirmed"), "{}", said(&stop));
    assert!(
        said(&stop).contains("held by ctrvs (pid"),
        "{}",
        said(&stop)
    );
    assert_eq!(jogged.status.code(), Some(143), "{}", said(&jogged));
    let at_stop = q1();
    std::thread::sleep(Duration::from_millis(800));
    let later = q1();
    eprintln!(
        "ctrvs-stop 1 s into a 25 mm jog: q1 moved {:.3} mm",
        at_stop - before
    );
    assert!(
        at_stop < before - 0.1,
        "the jog never moved: {before} -> {at_stop}"
    );
    assert!(
        at_stop > before - 24.0,
        "the jog ran to its end: {before} -> {at_stop}"
    );
    assert!(
        (later - at_stop).abs() < 1e-3,
        "still moving: {at_stop} -> {later}"
    );
}

/// The config an operator uses on `ctl`: config/grbl-sim.toml for a
/// simulator this test started, else `CTRVS_GRBL_CONFIG` or the bench's,
/// on its port, written into `dir`.
fn operator_config(ctl: &Controller, dir: &Path) -> PathBuf {
    let source = if ctl.pid_file.is_some() {
        "config/grbl-sim.toml".to_string()
    } else {
        std::env::var("CTRVS_GRBL_CONFIG").unwrap_or_else(|_| "config/grbl-bench.toml".into())
    };
    config_on_port(&source, &ctl.port, dir)
}

/// `bin --config config args...`, waited for.
fn run_with(bin: &str, config: &Path, args: &[&str]) -> std::process::Output {
    std::process::Command::new(bin)
        .arg("--config")
        .arg(config)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{e}"))
}

/// What a process said, stdout then stderr.
fn said(o: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// q1, q2 (mm) and q3 (deg) as `ctrvs hw status --json` reports them.
fn hw_status_q(config: &Path) -> Vec<f64> {
    let o = run_with(
        env!("CARGO_BIN_EXE_ctrvs"),
        config,
        &["hw", "status", "--json"],
    );
    let text = said(&o);
    let json = text
        .lines()
        .find(|l| l.starts_with('{'))
        .unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(json).unwrap_or_else(|e| panic!("{e}: {text}"));
    (0..3)
        .map(|i| v["q"][i].as_f64().unwrap_or(f64::NAN))
        .collect()
}

/// The config file `source` with its `port = ...` line set to `port`,
/// written into `dir`, for `ctrvs hw` as an operator runs it.
fn config_on_port(source: &str, port: &str, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(source).unwrap_or_else(|e| panic!("{source}: {e}"));
    let on_port: Vec<String> = text
        .lines()
        .map(|l| {
            if l.starts_with("port = ") {
                format!("port = {port:?}")
            } else {
                l.to_string()
            }
        })
        .collect();
    let config = dir.join("controller.toml");
    std::fs::write(&config, on_port.join("\n")).unwrap_or_else(|e| panic!("{e}"));
    config
}

/// Sends setting lines to the controller straight over its port (no ctrvs
/// command writes settings) and waits for each `ok`.
fn write_settings(port: &str, lines: &[&str]) {
    use std::io::{Read, Write};
    let mut p = serialport::new(port, 115_200)
        .timeout(Duration::from_millis(50))
        .open()
        .unwrap_or_else(|e| panic!("{port}: {e}"));
    // Whatever a fresh simulator says at start (its banner, `error:7` and
    // a settings dump for a new EEPROM file) is not an answer to us.
    let quiet = Instant::now() + Duration::from_millis(1500);
    while Instant::now() < quiet {
        let _ = p.read(&mut [0u8; 256]);
    }
    for line in lines {
        p.write_all(format!("{line}\n").as_bytes())
            .unwrap_or_else(|e| panic!("{e}"));
        let (mut got, end) = (String::new(), Instant::now() + Duration::from_secs(3));
        while !got.contains("ok") && !got.contains("error") && Instant::now() < end {
            let mut buf = [0u8; 256];
            if let Ok(n) = p.read(&mut buf) {
                got.push_str(&String::from_utf8_lossy(&buf[..n]));
            }
        }
        assert!(got.contains("ok"), "{line}: {got:?}");
    }
}

/// GRBL's homing cycle answers no `?`: `hw home` must wait it out, report
/// a cycle that ends in an alarm as a failure, and stop it on Ctrl-C with
/// a soft reset (the only stop the cycle obeys). With the limit pins read
/// inverted (`$5=1`) grbl-sim finds no switch: it seeks 1.5x the max
/// travel and ends in ALARM:9. Needs a simulator of its own (it changes
/// settings).
#[test]
#[ignore = "needs grbl-sim: set CTRVS_GRBL_SIM (the test changes its settings), run with --ignored"]
fn real_controller_hw_home_waits_for_the_cycle_and_stops_it_on_ctrl_c() {
    let ctl = Controller::get("hw_home", true);
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let config = config_on_port("config/grbl-sim.toml", &ctl.port, dir.path());
    let hw = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_ctrvs"))
            .arg("--config")
            .arg(&config)
            .arg("hw")
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("{e}"))
    };
    let said = |o: &std::process::Output| {
        format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        )
    };
    // A short travel: no switch is found after 1.5 x 4 mm per axis.
    write_settings(
        &ctl.port,
        &["$22=1", "$5=1", "$130=4", "$131=4", "$132=4", "$X"],
    );
    let t0 = Instant::now();
    let o = hw(&["home", "--timeout-s", "60"])
        .wait_with_output()
        .unwrap_or_else(|e| panic!("{e}"));
    eprintln!(
        "hw home took {:.1} s: {}",
        t0.elapsed().as_secs_f64(),
        said(&o)
    );
    assert_eq!(o.status.code(), Some(1), "{}", said(&o));
    assert!(said(&o).contains("homing failed: ALARM:9"), "{}", said(&o));

    // A long travel: Ctrl-C once the cycle runs.
    write_settings(&ctl.port, &["$X", "$132=100"]);
    let child = hw(&["home", "--timeout-s", "60"]);
    // The connect waits out the banner (2.5 s); the cycle then seeks Z
    // for 18 s at grbl-sim's 500 mm/min.
    std::thread::sleep(Duration::from_secs(5));
    let killed = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(killed.success());
    let o = child.wait_with_output().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(o.status.code(), Some(130), "{}", said(&o));
    assert!(said(&o).contains("SIGINT: stopped"), "{}", said(&o));
    let o = hw(&["status", "--json"])
        .wait_with_output()
        .unwrap_or_else(|e| panic!("{e}"));
    let json = said(&o);
    let line = json
        .lines()
        .find(|l| l.starts_with('{'))
        .unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {json}"));
    assert_eq!(v["state"], "alarm", "{v}");
    let z: f64 = v["raw"]
        .as_str()
        .and_then(|r| r.split("MPos:").nth(1))
        .and_then(|p| p.split([',', '|']).nth(2))
        .and_then(|z| z.parse().ok())
        .unwrap_or(f64::NAN);
    eprintln!("Z after the reset: {z}");
    assert!(z.abs() < 100.0, "the cycle ran on to Z {z} ({v})");
}

// ---- hardware in the loop against grbl-sim ---------------------------------

use std::path::PathBuf;

use crossterm::event::Event;
use ctrvs::config::Config;
use ctrvs::hw::MockRig;
use ctrvs::keymap::{Key, Keymap};
use ctrvs::runtime::telemetry::MotorTelemetry;
use ctrvs::runtime::{RigParts, Runtime, SimFrames, open_run_log};
use ctrvs::tui::app::Mode;
use ctrvs::tui::event::{CONFIRM_MIN_DELAY, Console, Exit, Signal};
use ctrvs::tui::ui::Theme;
use futures::channel::mpsc::{UnboundedSender, unbounded};
use ratatui::Terminal;
use ratatui::backend::TestBackend;

const HIL_WAIT: Duration = Duration::from_secs(120);

/// A grbl-sim this test started (killed on drop), or the one on CTRVS_GRBL_PORT.
struct Controller {
    port: String,
    pid_file: Option<PathBuf>,
}

impl Controller {
    /// Panics with the reason when neither variable is set.
    fn get(test: &str, must_own: bool) -> Controller {
        if let Ok(sim) = std::env::var("CTRVS_GRBL_SIM") {
            let port = std::env::temp_dir()
                .join(format!("ctrvs-grbl-sim-{test}-{}", std::process::id()))
                .join("ttyGRBL");
            let out = std::process::Command::new("bash")
                .arg("scripts/grbl-sim-pty.sh")
                .arg(&sim)
                .arg(&port)
                .output()
                .expect("run scripts/grbl-sim-pty.sh");
            assert!(
                out.status.success(),
                "grbl-sim did not start: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            let pid_file = port.with_file_name("socat.pid");
            return Controller {
                port: port.display().to_string(),
                pid_file: Some(pid_file),
            };
        }
        match std::env::var("CTRVS_GRBL_PORT") {
            Ok(port) if !must_own => Controller {
                port,
                pid_file: None,
            },
            // Run on purpose (`--ignored`) without a controller: a failure
            // that says why, never a pass that tested nothing.
            _ => panic!(
                "{test}: set CTRVS_GRBL_SIM=PATH/TO/grbl_sim.exe{} (docs/grbl.md); nothing can be tested without a controller",
                if must_own { "" } else { " or CTRVS_GRBL_PORT" }
            ),
        }
    }

    /// Kills the simulator (the link-loss test).
    fn kill(&mut self) {
        if let Some(pid) = self
            .pid_file
            .take()
            .and_then(|f| std::fs::read_to_string(f).ok())
        {
            let _ = std::process::Command::new("kill").arg(pid.trim()).status();
        }
    }
}

impl Drop for Controller {
    fn drop(&mut self) {
        self.kill();
    }
}

/// config/grbl-sim.toml on `port`, recording into `dir`.
fn hil_config(port: &str, dir: &Path) -> Config {
    let mut c = load_config(Path::new("config/grbl-sim.toml")).unwrap_or_else(|e| panic!("{e}"));
    c.motors.port = port.to_string();
    c.record.enabled = true;
    c.record.dir = dir.to_path_buf();
    c
}

/// The console on the HIL rig, keys injected, drawn on a TestBackend.
struct Hil {
    keys: UnboundedSender<std::io::Result<Event>>,
    signals: tokio::sync::mpsc::Sender<Signal>,
    handle: tokio::task::JoinHandle<(Exit, Console)>,
    mode: tokio::sync::watch::Receiver<Mode>,
    log: PathBuf,
    position: tokio::sync::watch::Receiver<MotorTelemetry>,
    _dir: tempfile::TempDir,
}

impl Hil {
    fn start(port: &str) -> Hil {
        let dir = tempfile::tempdir().expect("tmp");
        let config = hil_config(port, dir.path());
        let parts = RigParts::build(&config, &MockRig::new(&config), SimFrames::Rendered)
            .unwrap_or_else(|e| panic!("HIL rig: {e}"));
        let log = open_run_log(&config, None).expect("run log");
        let path = PathBuf::from(log.path().expect("recording"));
        let runtime = Runtime::start(&config, parts, log).expect("runtime");
        let position = runtime.motor_telemetry();
        let keymap = Keymap::default_keymap().expect("keymap");
        let mut console = Console::new(&config, keymap, runtime, Theme::PLAIN);
        let mode = console.watch_mode();
        let (keys, key_rx) = unbounded();
        let (signals, sig_rx) = tokio::sync::mpsc::channel(4);
        let handle = tokio::spawn(async move {
            let mut terminal = Terminal::new(TestBackend::new(120, 40)).expect("terminal");
            let exit = console.run(&mut terminal, key_rx, sig_rx).await;
            (exit, console)
        });
        Hil {
            keys,
            signals,
            handle,
            mode,
            log: path,
            position,
            _dir: dir,
        }
    }

    fn press(&self, key: &str) {
        let ev = Key::parse(key).expect(key).to_event();
        let _ = self.keys.unbounded_send(Ok(Event::Key(ev)));
    }

    fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    async fn wait_log(&self, pred: impl Fn(&str) -> bool) -> bool {
        let deadline = Instant::now() + HIL_WAIT;
        while Instant::now() < deadline {
            if pred(&self.log_text()) {
                return true;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        false
    }

    async fn wait_mode(&mut self, mode: Mode) -> bool {
        tokio::time::timeout(HIL_WAIT, self.mode.wait_for(|m| *m == mode))
            .await
            .is_ok_and(|r| r.is_ok())
    }

    async fn arm(&mut self) {
        self.press("R");
        std::thread::sleep(CONFIRM_MIN_DELAY * 4);
        self.press("y");
        self.press("a");
        assert!(self.wait_mode(Mode::Idle).await, "armed");
    }

    async fn init(&mut self) {
        self.press("i");
        assert!(
            self.wait_log(|t| t.contains("init ok") || t.contains("init failed"))
                .await,
            "{}",
            self.log_text()
        );
        assert!(self.log_text().contains("init ok"), "{}", self.log_text());
        assert!(self.wait_mode(Mode::Idle).await);
    }
}

/// Waits until the reported position has stayed put for half a second
/// (motion ended) and returns it; None if it never settles or is unknown.
async fn settled(position: &tokio::sync::watch::Receiver<MotorTelemetry>) -> Option<JointVector> {
    let deadline = Instant::now() + HIL_WAIT;
    let mut last = position.borrow().position_rad?;
    let mut since = Instant::now();
    while Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(50)).await;
        let now = position.borrow().position_rad?;
        if (now - last).norm() > 1e-9 {
            last = now;
            since = Instant::now();
        } else if since.elapsed() >= Duration::from_millis(500) {
            return Some(now);
        }
    }
    None
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs grbl-sim or a GRBL 1.1 controller: set CTRVS_GRBL_SIM or CTRVS_GRBL_PORT, run with --ignored"]
async fn hil_every_law_reaches_the_target_on_real_firmware() {
    let ctl = Controller::get("hil_every_law", false);
    let mut s = Hil::start(&ctl.port);
    s.arm().await;
    s.init().await;
    // Every law in the console's `l` order, starting from the configured one.
    let first = load_config(Path::new("config/grbl-sim.toml"))
        .unwrap_or_else(|e| panic!("{e}"))
        .servo
        .law;
    let mut law = first;
    let mut n = 0;
    loop {
        let side = if n % 2 == 0 { "left" } else { "right" };
        for _ in 0..4 {
            s.press(side);
        }
        s.press("s");
        let t0 = Instant::now();
        assert!(
            s.wait_log(|t| t.matches("target reached").count() > n || t.contains("servo failed"))
                .await,
            "{law:?}: {}",
            s.log_text()
        );
        assert!(!s.log_text().contains("servo failed"), "{}", s.log_text());
        assert!(s.wait_mode(Mode::Done).await);
        eprintln!(
            "HIL {law:?}: target reached in {:.1} s",
            t0.elapsed().as_secs_f64()
        );
        n += 1;
        law = law.next();
        if law == first {
            break;
        }
        s.press("l");
    }
    let steps = s.log_text().matches("\nstep,").count();
    let run = ctrvs::record::read_run(&s.log).expect("run log parses");
    eprintln!(
        "HIL: {n} laws reached the target, {steps} servo steps on grbl-sim, {:.2} servo steps/s while servoing",
        run.servo_steps_per_s()
    );
    s.press("q");
    std::thread::sleep(CONFIRM_MIN_DELAY * 4);
    s.press("y");
    let (exit, _) = tokio::time::timeout(HIL_WAIT, s.handle)
        .await
        .expect("ended")
        .expect("task");
    assert_eq!(exit, Exit::Quit);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs grbl-sim or a GRBL 1.1 controller: set CTRVS_GRBL_SIM or CTRVS_GRBL_PORT, run with --ignored"]
async fn hil_stop_mid_servo_ends_motion_on_the_wire() {
    let ctl = Controller::get("hil_stop", false);
    let mut s = Hil::start(&ctl.port);
    s.arm().await;
    s.init().await;
    for _ in 0..10 {
        s.press("left");
    }
    s.press("s");
    assert!(s.wait_log(|t| t.matches("\nstep,").count() >= 3).await);
    s.press("space");
    assert!(s.wait_mode(Mode::Stopped).await);
    let at = settled(&s.position).await;
    assert!(
        at.is_some(),
        "motion did not end, or the position was lost, after STOP: {}",
        s.log_text()
    );
    let steps_then = s.log_text().matches("\nstep,").count();
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(
        s.log_text().matches("\nstep,").count(),
        steps_then,
        "servo went on"
    );
    assert!(s.log_text().contains("STOP: operator STOP key"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs grbl-sim or a GRBL 1.1 controller: set CTRVS_GRBL_SIM or CTRVS_GRBL_PORT, run with --ignored"]
async fn hil_sighup_mid_jog_ends_motion_on_the_wire() {
    let ctl = Controller::get("hil_sighup", false);
    let mut s = Hil::start(&ctl.port);
    s.arm().await;
    let before = s.position.borrow().position_rad.expect("position known");
    s.press("tab"); // coarse: a jog of ~2.5 mm, about a second on grbl-sim
    s.press("2");
    tokio::time::sleep(Duration::from_millis(250)).await;
    s.signals.send(Signal::Hup).await.expect("signal");
    let (exit, console) = tokio::time::timeout(HIL_WAIT, s.handle)
        .await
        .expect("ended")
        .expect("task");
    assert_eq!(exit, Exit::Signal(Signal::Hup));
    // The console returned its runtime: the motor thread still reports.
    let position = console.runtime.motor_telemetry();
    let b = settled(&position).await.unwrap_or_else(|| {
        panic!(
            "motion did not end, or the position was lost, after SIGHUP: {}",
            std::fs::read_to_string(&s.log).unwrap_or_default()
        )
    });
    let coarse = JointVector::from(
        load_config(Path::new("config/grbl-sim.toml"))
            .unwrap_or_else(|e| panic!("{e}"))
            .console
            .jog_coarse_rad,
    );
    let moved = (b - before)[0];
    eprintln!(
        "SIGHUP 250 ms into a {:.2} rad jog: moved {moved:.3} rad",
        coarse[0]
    );
    assert!(
        moved < coarse[0] * 0.9,
        "the jog ran to its end ({moved} rad)"
    );
    assert!(
        std::fs::read_to_string(&s.log)
            .unwrap_or_default()
            .contains("STOP: signal: SIGHUP")
    );
}

/// `d` 250 ms into a coarse jog ends it on the wire, without the latch,
/// and arming again at once brings back neither it nor the jog queued
/// behind it. Until 2026-12-24 the jog ran its whole 2.6 s under DISARMED.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs grbl-sim or a GRBL 1.1 controller: set CTRVS_GRBL_SIM or CTRVS_GRBL_PORT, run with --ignored"]
async fn hil_disarm_mid_jog_ends_motion_on_the_wire() {
    let ctl = Controller::get("hil_disarm", false);
    let mut s = Hil::start(&ctl.port);
    s.arm().await;
    let before = s.position.borrow().position_rad.expect("position known");
    s.press("tab"); // coarse: a jog of ~2.5 mm, about 2.6 s on grbl-sim
    s.press("2");
    s.press("2");
    tokio::time::sleep(Duration::from_millis(250)).await;
    s.press("d");
    assert!(s.wait_mode(Mode::Disarmed).await);
    s.press("a");
    assert!(s.wait_mode(Mode::Idle).await);
    let after = settled(&s.position).await.unwrap_or_else(|| {
        panic!(
            "motion did not end, or the position was lost, after the disarm: {}",
            s.log_text()
        )
    });
    let coarse = JointVector::from(
        load_config(Path::new("config/grbl-sim.toml"))
            .unwrap_or_else(|e| panic!("{e}"))
            .console
            .jog_coarse_rad,
    );
    let moved = (after - before)[0];
    eprintln!(
        "disarm 250 ms into a {:.2} rad jog, armed again: moved {moved:.3} rad",
        coarse[0]
    );
    assert!(moved < coarse[0] * 0.9, "the jog ran on ({moved} rad)");
    let log = s.log_text();
    assert!(
        log.contains("motors stopped: disarmed by the operator"),
        "{log}"
    );
    assert!(!log.contains("STOP: "), "a disarm is not a STOP: {log}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs grbl-sim: set CTRVS_GRBL_SIM (the test kills the simulator), run with --ignored"]
async fn hil_link_loss_latches_stop_with_a_readable_reason() {
    let mut ctl = Controller::get("hil_link_loss", true);
    let mut s = Hil::start(&ctl.port);
    s.arm().await;
    ctl.kill();
    assert!(
        s.wait_mode(Mode::Stopped).await,
        "no STOP after the link died"
    );
    assert!(
        s.wait_log(|t| t.contains("STOP: motor link")).await,
        "{}",
        s.log_text()
    );
    let line = s
        .log_text()
        .lines()
        .find(|l| l.contains("STOP: motor link"))
        .map(str::to_owned)
        .unwrap_or_default();
    eprintln!("link loss: {line}");
}

/// A pty between the console and the controller that timestamps every
/// real-time stop byte going out and can hold back what comes in (so the
/// motor thread is left waiting on a reply).
struct WireTap {
    port: String,
    stops: std::sync::Arc<std::sync::Mutex<Vec<Instant>>>,
    reply_delay_ms: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl WireTap {
    fn between(controller: &str) -> WireTap {
        use serialport::SerialPort;
        use std::io::{ErrorKind, Read, Write};
        use std::sync::atomic::Ordering;
        let (mut master, slave) = serialport::TTYPort::pair().expect("pty pair");
        let port = slave.name().expect("slave name");
        // Closed, so the driver can open it exclusively; until it does, the
        // master reads EIO, which the forwarders below wait out.
        drop(slave);
        let mut ctl = serialport::new(controller, 115_200)
            .timeout(Duration::from_millis(5))
            .open_native()
            .expect("open the controller");
        master
            .set_timeout(Duration::from_millis(5))
            .expect("timeout");
        let stops = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let delay = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let mut console_rx = master.try_clone_native().expect("clone");
        let mut ctl_tx = ctl.try_clone_native().expect("clone");
        let seen = stops.clone();
        std::thread::spawn(move || {
            let mut buf = [0u8; 256];
            loop {
                match console_rx.read(&mut buf) {
                    Ok(n) if n > 0 => {
                        let at = Instant::now();
                        if buf[..n].iter().any(|b| matches!(b, 0x85 | b'!' | 0x18)) {
                            seen.lock().unwrap_or_else(|p| p.into_inner()).push(at);
                        }
                        if ctl_tx.write_all(&buf[..n]).is_err() {
                            return;
                        }
                    }
                    Ok(_) => {}
                    Err(e) if e.kind() == ErrorKind::TimedOut => {}
                    Err(_) => std::thread::sleep(Duration::from_millis(5)),
                }
            }
        });
        let held = delay.clone();
        std::thread::spawn(move || {
            // Each chunk leaves `delay` after it arrived (not after the one
            // before it), so holding replies back never builds a backlog.
            let mut queue: std::collections::VecDeque<(Instant, Vec<u8>)> =
                std::collections::VecDeque::new();
            let mut buf = [0u8; 256];
            loop {
                match ctl.read(&mut buf) {
                    Ok(n) if n > 0 => queue.push_back((Instant::now(), buf[..n].to_vec())),
                    Ok(_) => {}
                    Err(e) if e.kind() == ErrorKind::TimedOut => {}
                    Err(_) => return,
                }
                let d = Duration::from_millis(held.load(Ordering::SeqCst));
                while queue.front().is_some_and(|(at, _)| at.elapsed() >= d) {
                    let Some((_, bytes)) = queue.pop_front() else {
                        break;
                    };
                    if master.write_all(&bytes).is_err() {
                        return;
                    }
                }
            }
        });
        WireTap {
            port,
            stops,
            reply_delay_ms: delay,
        }
    }

    /// The first stop byte seen at or after `since`.
    fn first_stop_after(&self, since: Instant) -> Option<Instant> {
        let stops = self.stops.lock().unwrap_or_else(|p| p.into_inner());
        stops.iter().copied().find(|t| *t >= since)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs grbl-sim or a GRBL 1.1 controller: set CTRVS_GRBL_SIM or CTRVS_GRBL_PORT, run with --ignored"]
async fn hil_stop_reaches_the_wire_at_once_while_the_motor_thread_waits_on_a_reply() {
    let ctl = Controller::get("hil_stop_wire", false);
    let tap = WireTap::between(&ctl.port);
    let mut s = Hil::start(&tap.port);
    s.arm().await;
    s.init().await;
    let held = Duration::from_millis(300);
    let mut latencies = Vec::new();
    for round in 0..12 {
        for _ in 0..3 {
            s.press(if round % 2 == 0 { "left" } else { "right" });
        }
        let steps = s.log_text().matches("\nstep,").count();
        s.press("s");
        assert!(
            s.wait_log(
                |t| t.matches("\nstep,").count() >= steps + 2 || t.contains("target reached")
            )
            .await
        );
        // Replies now come 300 ms late: the motor thread is left waiting
        // on one (the ok of its jog, or the status after it).
        tap.reply_delay_ms
            .store(held.as_millis() as u64, std::sync::atomic::Ordering::SeqCst);
        tokio::time::sleep(Duration::from_millis(100)).await;
        let pressed = Instant::now();
        s.press("space");
        let deadline = Instant::now() + HIL_WAIT;
        while tap.first_stop_after(pressed).is_none() && Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        let on_wire = tap
            .first_stop_after(pressed)
            .expect("a stop byte on the wire");
        tap.reply_delay_ms
            .store(0, std::sync::atomic::Ordering::SeqCst);
        let latency = on_wire - pressed;
        assert!(
            latency < held,
            "round {round}: the STOP waited for the held reply ({latency:?})"
        );
        latencies.push(latency.as_secs_f64() * 1e3);
        assert!(s.wait_mode(Mode::Stopped).await);
        assert!(
            settled(&s.position).await.is_some(),
            "position lost after STOP"
        );
        s.arm().await;
    }
    latencies.sort_by(f64::total_cmp);
    let p = |q: f64| latencies[((latencies.len() - 1) as f64 * q).round() as usize];
    eprintln!(
        "STOP key event -> first stop byte on the wire, motor thread waiting on a held reply, {} STOPs ({}): p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        latencies.len(),
        crate::support::build_kind(),
        p(0.5),
        p(0.99),
        p(1.0)
    );
}
