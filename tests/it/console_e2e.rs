//! End to end on the mock rig: the real console loop (keys in, TestBackend
//! out), the real runtime threads, the mock motors' timestamped log.
//! Waits are for conditions with generous timeouts; nothing asserts on time.

use std::io;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use crossterm::event::Event;
use ctrvs::commands::console::{EXIT_PANIC, EXIT_SIGHUP, exit_code};
use ctrvs::config::{Config, LawName};
use ctrvs::hw::MockRig;
use ctrvs::hw::mock::MotorEventKind;
use ctrvs::keymap::{Key, Keymap};
use ctrvs::record::RunLog;
use ctrvs::record::read_run;
use ctrvs::runtime::workers::WorkerFault;
use ctrvs::runtime::{RigParts, Runtime, SharedLog, SimFrames, open_run_log};
use ctrvs::tui::app::{Command, Mode};
use ctrvs::tui::event::{CONFIRM_MIN_DELAY, Console, Exit, Signal};
use ctrvs::tui::ui::Theme;
use futures::channel::mpsc::{UnboundedSender, unbounded};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use tokio::sync::mpsc;

use crate::support::build_kind;

const WAIT: Duration = Duration::from_secs(90);

fn fast_config() -> Config {
    let mut c = Config::default();
    c.camera.fps = 200.0;
    c.record.enabled = true;
    c
}

struct Session {
    keys: UnboundedSender<io::Result<Event>>,
    signals: mpsc::Sender<Signal>,
    handle: tokio::task::JoinHandle<(Exit, Console)>,
    rig: MockRig,
    log: PathBuf,
    mode: tokio::sync::watch::Receiver<Mode>,
    _dir: tempfile::TempDir,
}

fn start(config: &Config) -> Session {
    start_with(config, None)
}

/// A session whose runtime has `fault` injected into one worker.
fn start_with(config: &Config, fault: Option<WorkerFault>) -> Session {
    let dir = tempfile::tempdir().expect("tmp");
    let log = open_run_log(config, Some(dir.path())).expect("run log");
    let path = PathBuf::from(log.path().expect("recording"));
    start_on(config, fault, log, path, dir)
}

/// A session recording to `log` (its file at `path`).
fn start_on(
    config: &Config,
    fault: Option<WorkerFault>,
    log: SharedLog,
    path: PathBuf,
    dir: tempfile::TempDir,
) -> Session {
    let rig = MockRig::new(config);
    let parts = RigParts {
        fault,
        ..RigParts::build(config, &rig, SimFrames::GeometryOnly).expect("rig")
    };
    let runtime = Runtime::start(config, parts, log).expect("start");
    let keymap = Keymap::default_keymap().expect("keymap");
    let mut console = Console::new(config, keymap, runtime, Theme::PLAIN);
    let mode = console.watch_mode();
    let (keys, key_rx) = unbounded();
    let (signals, sig_rx) = mpsc::channel(4);
    let handle = tokio::spawn(async move {
        let mut terminal = Terminal::new(TestBackend::new(120, 40)).expect("terminal");
        let exit = console.run(&mut terminal, key_rx, sig_rx).await;
        (exit, console)
    });
    Session {
        keys,
        signals,
        handle,
        rig,
        log: path,
        mode,
        _dir: dir,
    }
}

impl Session {
    fn press(&self, key: &str) -> Instant {
        let ev = Key::parse(key).expect(key).to_event();
        let at = Instant::now();
        // After a quit the loop is gone and a key has nowhere to go; that is fine.
        let _ = self.keys.unbounded_send(Ok(Event::Key(ev)));
        at
    }

    /// Waits until the app is in `mode`; false on timeout.
    async fn wait_mode(&mut self, mode: Mode) -> bool {
        tokio::time::timeout(WAIT, self.mode.wait_for(|m| *m == mode))
            .await
            .is_ok_and(|r| r.is_ok())
    }

    fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Waits until the run log satisfies `pred`; false on timeout.
    async fn wait_log(&self, pred: impl Fn(&str) -> bool) -> bool {
        wait_text(&self.log, pred).await
    }

    /// Waits long enough that a confirmation is not taken for pasted text.
    fn pause_before_answering(&self) {
        std::thread::sleep(CONFIRM_MIN_DELAY * 4);
    }

    async fn quit(self) -> (Exit, Console, MockRig, PathBuf, tempfile::TempDir) {
        self.press("q");
        self.pause_before_answering();
        self.press("y");
        // A STOP that the app took in the meantime closes the question; in
        // STOPPED, q quits at once. (After a quit the key goes nowhere.)
        self.pause_before_answering();
        self.press("q");
        let (exit, console) = tokio::time::timeout(WAIT, self.handle)
            .await
            .expect("console ended")
            .expect("console task");
        (exit, console, self.rig, self.log, self._dir)
    }

    fn arm(&self) {
        self.press("R");
        self.pause_before_answering();
        self.press("y");
        self.press("a");
    }

    /// Arms, initialises the Jacobian and waits for IDLE (the app takes the
    /// init report on its own turn).
    async fn arm_and_initialise(&mut self) {
        self.arm();
        self.press("i");
        assert!(
            self.wait_log(|t| t.contains("init ok")).await,
            "{}",
            self.log_text()
        );
        assert!(self.wait_mode(Mode::Idle).await, "no IDLE after init");
    }

    /// Arms, initialises, moves the target 10 key presses left and starts
    /// the servo; returns once its first step is in the run log.
    async fn servoing_towards_a_moved_target(&mut self) {
        self.arm_and_initialise().await;
        for _ in 0..10 {
            self.press("left");
        }
        self.press("s");
        assert!(self.wait_log(|t| t.contains("\nstep,")).await);
    }
}

/// Armed and in IDLE, then every motor call takes `delay`: a slow link
/// (not a silent one: the link timeout is long).
async fn armed_on_a_slow_link(delay: Duration) -> Session {
    let mut config = fast_config();
    config.safety.link_timeout_ms = 10_000;
    let mut s = start(&config);
    s.arm();
    assert!(s.wait_mode(Mode::Idle).await);
    s.rig.faults().link_delay = delay;
    s
}

/// STOP, then `R y a` at an operator's pace; when IDLE again.
async fn stop_and_rearm(s: &mut Session) -> Instant {
    s.press("space");
    assert!(s.wait_mode(Mode::Stopped).await);
    s.arm();
    assert!(s.wait_mode(Mode::Idle).await);
    Instant::now()
}

/// Waits until the file's text satisfies `pred`; false on timeout.
async fn wait_text(path: &std::path::Path, pred: impl Fn(&str) -> bool) -> bool {
    let deadline = Instant::now() + WAIT;
    while Instant::now() < deadline {
        if pred(&std::fs::read_to_string(path).unwrap_or_default()) {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    false
}

fn count(text: &str, needle: &str) -> usize {
    text.matches(needle).count()
}

/// Moves the mock motors got at or after `since`.
fn moves_since(rig: &MockRig, since: Instant) -> usize {
    rig.events()
        .iter()
        .filter(|e| e.at >= since && matches!(e.kind, MotorEventKind::Move(_)))
        .count()
}

/// Moves after the first stop at or after `since`.
fn moves_after_stop(rig: &MockRig, since: Instant) -> (Option<Instant>, usize) {
    let ev = rig.events();
    let stop = ev
        .iter()
        .find(|e| e.at >= since && e.kind == MotorEventKind::Stop)
        .map(|e| e.at);
    let n = stop.map_or(0, |s| {
        ev.iter()
            .filter(|e| e.at > s && matches!(e.kind, MotorEventKind::Move(_)))
            .count()
    });
    (stop, n)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn arm_init_servo_reaches_the_target_with_every_law() {
    let config = fast_config();
    let mut s = start(&config);
    s.arm_and_initialise().await;
    let targets = [
        [320.0, 240.0],
        [300.0, 240.0],
        [300.0, 260.0],
        [320.0, 260.0],
        [320.0, 240.0],
    ];
    assert_eq!(targets.len(), LawName::ALL.len(), "one run per law");
    for (n, key) in ["", "left left", "down down", "right right", "up up"]
        .iter()
        .enumerate()
    {
        for k in key.split_whitespace() {
            s.press(k);
        }
        if n > 0 {
            s.press("l"); // next law
        }
        s.press("s");
        assert!(
            s.wait_log(|t| count(t, "target reached") > n || t.contains("servo failed"))
                .await,
            "run {n}: {}",
            s.log_text()
        );
        assert!(!s.log_text().contains("servo failed"), "{}", s.log_text());
        // The app takes the report on its own turn; keys wait for it.
        assert!(
            s.wait_mode(Mode::Done).await,
            "run {n}: app did not reach DONE"
        );
        let pixel = s.rig.plant().view().pixel.expect("marker in view");
        let [tu, tv] = targets[n];
        let d = ((pixel.0 - tu).powi(2) + (pixel.1 - tv).powi(2)).sqrt();
        assert!(
            d <= config.servo.target_radius_px + 1.0,
            "run {n}: {d} px from target"
        );
    }
    let (exit, console, _rig, log, _dir) = s.quit().await;
    assert_eq!(exit, Exit::Quit);
    assert_eq!(console.app.mode, Mode::Stopped, "quitting stops");
    let run = read_run(&log).expect("run log parses");
    let laws: std::collections::BTreeSet<String> =
        run.step_modes.iter().map(|(_, l)| l.clone()).collect();
    assert_eq!(
        laws.len(),
        LawName::ALL.len(),
        "steps recorded for every law: {laws:?}"
    );
    assert!(run.steps.iter().all(|r| r.cond.is_finite()));
    let rate = run.servo_steps_per_s();
    assert!(rate > 0.0, "every servo run is found in the log");
    println!(
        "mock rig: {rate:.1} servo steps/s while servoing ({})",
        build_kind()
    );
}

/// In the bending channel jo-robust's estimate is contradicted and it
/// measures J again by jogging each joint out and back: the console says
/// so in the run log and the event panel before the jogs, which are not
/// steps towards the target.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_console_says_when_jo_robust_measures_j_again() {
    let config = fast_config();
    let q1_breakaway = config.study.confined.contact.breakaway[0];
    servo_in_the_channel_and_expect(config, q1_breakaway, "measuring J again").await;
}

/// Where friction holds a jog of the re-measurement (q1's break-away 20 %
/// above the default), the console says why q1 then moves twice as far.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_console_says_when_a_held_jog_is_repeated_longer() {
    let said = "q1's jog left the marker still (held by friction?): jogging it again at 2x";
    servo_in_the_channel_and_expect(fast_config(), 1.2, said).await;
}

/// Runs jo-robust from the console with the study's channel and contact
/// (q1's break-away `q1_breakaway_mm`) and checks that the run log and the
/// event panel say `said` before the run ends.
async fn servo_in_the_channel_and_expect(mut config: Config, q1_breakaway_mm: f64, said: &str) {
    config
        .plant
        .obstacles
        .push(ctrvs::study::scenarios::study_channel(&config));
    config.plant.contact = config.study.confined.contact.clone();
    config.plant.contact.breakaway[0] = q1_breakaway_mm;
    config.servo.law = LawName::JoRobust;
    let mut s = start(&config);
    s.arm_and_initialise().await;
    s.press("s");
    assert!(
        s.wait_log(|t| t.contains(said)
            || t.contains("target reached")
            || t.contains("servo failed"))
            .await,
        "{}",
        s.log_text()
    );
    assert!(s.log_text().contains(said), "{}", s.log_text());
    let (_, console, ..) = s.quit().await;
    assert!(
        console.app.log.iter().any(|e| e.contains(said)),
        "not in the event panel"
    );
}

/// Each of a pose's frames is a fresh one: the console waits for it and
/// does not feed one observation four times, nor wait for ever.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn init_with_several_frames_per_pose_finishes_in_the_console() {
    let mut config = fast_config();
    config.servo.init_frames_per_pose = 4;
    let mut s = start(&config);
    s.arm_and_initialise().await;
    let (_, console, ..) = s.quit().await;
    assert_eq!(console.app.mode, Mode::Stopped, "quitting stops");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_2_stop_during_jog_reaches_the_motors_and_the_latch_holds() {
    let s = start(&fast_config());
    s.arm();
    // Jogging as a held key does (at most two jogs are in flight, so the
    // presses are spaced), until the motors have moved five times.
    for _ in 0..200 {
        s.press("2");
        tokio::time::sleep(Duration::from_millis(20)).await;
        if s.rig.events().len() >= 5 {
            break;
        }
    }
    assert!(s.wait_log(|_| s.rig.events().len() >= 5).await);
    let sent = s.press("space");
    for _ in 0..10 {
        s.press("2"); // jog keys after STOP must not move anything
        s.press("a"); // nor can arming without reset + confirm
    }
    assert!(s.wait_log(|t| t.contains("STOP: operator STOP key")).await);
    let (exit, console, rig, _, _dir) = s.quit().await;
    assert_eq!(exit, Exit::Quit);
    let (stop, moves) = moves_after_stop(&rig, sent);
    let stop = stop.expect("the mock motors got a stop");
    assert_eq!(moves, 0, "no move after the stop");
    println!(
        "jog: key -> motor stop {:.3} ms ({})",
        (stop - sent).as_secs_f64() * 1e3,
        build_kind()
    );
    assert_eq!(console.app.mode, Mode::Stopped);
    assert!(console.runtime.latch.is_stopped());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_2_stop_during_servo_and_key_to_stop_latency() {
    let mut config = fast_config();
    // A target the servo cannot reach quickly keeps the loop busy.
    config.servo.eta_px = 2.0;
    let mut s = start(&config);
    s.arm_and_initialise().await;
    let mut latencies = Vec::new();
    for round in 0..12 {
        let steps_before = count(&s.log_text(), "\nstep,");
        s.press(if round % 2 == 0 { "left" } else { "right" });
        s.press(if round % 2 == 0 { "left" } else { "right" });
        s.press("s");
        assert!(
            s.wait_log(|t| count(t, "\nstep,") >= steps_before + 3)
                .await,
            "round {round}: servo did not step"
        );
        let sent = s.press("space");
        s.press("s"); // servo after STOP must do nothing
        assert!(
            s.wait_log(|_| moves_after_stop(&s.rig, sent).0.is_some())
                .await
        );
        let (stop, moves) = moves_after_stop(&s.rig, sent);
        assert_eq!(moves, 0, "round {round}: a move after the stop");
        latencies.push((stop.expect("stop") - sent).as_secs_f64() * 1e3);
        s.arm();
    }
    let (_, console, _, _, _dir) = s.quit().await;
    assert_eq!(console.app.mode, Mode::Stopped);
    latencies.sort_by(f64::total_cmp);
    let p = |q: f64| latencies[((latencies.len() - 1) as f64 * q).round() as usize];
    println!(
        "servo busy: key -> motor stop latency over {} STOPs ({}): p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        latencies.len(),
        build_kind(),
        p(0.5),
        p(0.99),
        p(1.0)
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_2_heartbeat_loss_stops_the_motors() {
    let mut config = fast_config();
    config.safety.heartbeat_timeout_ms = 100;
    config.record.enabled = false;
    let rig = MockRig::new(&config);
    // No UI loop: nobody beats the heartbeat.
    let rt = Runtime::start(
        &config,
        RigParts::build(&config, &rig, SimFrames::GeometryOnly).expect("rig"),
        ctrvs::runtime::SharedLog::none(),
    )
    .expect("start");
    rt.apply(&Command::ClearStop, "STOPPED");
    rt.heartbeat.beat();
    rt.apply(&Command::Arm, "DISARMED");
    let since = Instant::now();
    let deadline = since + WAIT;
    while !rt.latch.is_stopped() && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert!(rt.latch.is_stopped());
    assert!(
        rt.latch.reason().contains("heartbeat"),
        "{}",
        rt.latch.reason()
    );
    while moves_after_stop(&rig, since).0.is_none() && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert!(
        moves_after_stop(&rig, since).0.is_some(),
        "motors got the stop"
    );
    rt.shutdown(Duration::from_millis(500));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_2_simulated_sighup_stops_the_motors_then_ends_with_its_code() {
    let s = start(&fast_config());
    s.arm();
    s.press("2");
    assert!(s.wait_log(|t| t.contains("armed")).await);
    let sent = Instant::now();
    s.signals.send(Signal::Hup).await.expect("signal");
    let (exit, console) = tokio::time::timeout(WAIT, s.handle)
        .await
        .expect("ended")
        .expect("task");
    assert_eq!(exit, Exit::Signal(Signal::Hup));
    assert_eq!(exit_code(&exit), EXIT_SIGHUP);
    assert!(console.runtime.latch.reason().contains("SIGHUP"));
    let deadline = Instant::now() + WAIT;
    while moves_after_stop(&s.rig, sent).0.is_none() && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert!(
        moves_after_stop(&s.rig, sent).0.is_some(),
        "motors got the stop"
    );
    assert!(
        wait_text(&s.log, |t| t.contains("STOP: signal: SIGHUP")).await,
        "recorded with its reason: {}",
        std::fs::read_to_string(&s.log).unwrap_or_default()
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_2_lost_terminal_stops_the_motors() {
    let s = start(&fast_config());
    s.arm();
    assert!(s.wait_log(|t| t.contains("armed")).await);
    let sent = Instant::now();
    s.keys.close_channel();
    let (exit, console) = tokio::time::timeout(WAIT, s.handle)
        .await
        .expect("ended")
        .expect("task");
    assert!(matches!(exit, Exit::TerminalLost(_)), "{exit:?}");
    assert!(console.runtime.latch.is_stopped());
    let deadline = Instant::now() + WAIT;
    while moves_after_stop(&s.rig, sent).0.is_none() && Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert!(moves_after_stop(&s.rig, sent).0.is_some());
}

/// Invariant 4 when the disk is full: the run log cannot write (here
/// `/dev/full`, which answers every write with ENOSPC) and the console
/// says so, once in the events panel and with the rows lost in every
/// snapshot (the status bar's REC FAILED), instead of showing REC as if
/// the session were recorded.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_4_a_full_disk_is_told_not_silent() {
    let file = std::fs::File::options()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full");
    let log = SharedLog::new(Some(RunLog::on_file(file, "/dev/full".into())));
    let dir = tempfile::tempdir().expect("tmp");
    let mut s = start_on(&fast_config(), None, log, "/dev/full".into(), dir);
    s.arm();
    assert!(s.wait_mode(Mode::Idle).await);
    let (_, mut console, ..) = s.quit().await;
    let told: Vec<&String> = console
        .app
        .log
        .iter()
        .filter(|l| l.starts_with("run log: write failed"))
        .collect();
    assert_eq!(told.len(), 1, "{:?}", console.app.log);
    assert!(told[0].contains("No space left"), "{}", told[0]);
    let failure = console.runtime.run_log().failure().expect("failure kept");
    assert!(failure.lost_rows >= 3, "{failure:?}");
    assert_eq!(console.runtime.snapshot().record_failure, Some(failure));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_2_marker_lost_while_servoing_trips_the_stop() {
    let mut config = fast_config();
    config.servo.eta_px = 2.0;
    let mut s = start(&config);
    s.servoing_towards_a_moved_target().await;
    s.rig.faults().marker_lost = true;
    assert!(
        s.wait_log(|t| t.contains("STOP: marker lost for")).await,
        "{}",
        s.log_text()
    );
    let (_, console, _, _, _dir) = s.quit().await;
    assert_eq!(console.app.mode, Mode::Stopped);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_3_a_jog_that_would_cross_a_joint_limit_stops_and_never_crosses() {
    let config = fast_config();
    let s = start(&config);
    s.arm();
    s.press("tab"); // coarse steps
    let moves = |rig: &MockRig| {
        rig.events()
            .iter()
            .filter(|e| matches!(e.kind, MotorEventKind::Move(_)))
            .count()
    };
    for _ in 0..60 {
        // One jog at a time: the command queue refuses when full, by design.
        let before = moves(&s.rig);
        s.press("1"); // q1 - towards q_min = 20 mm
        assert!(
            s.wait_log(|t| moves(&s.rig) > before || t.contains("STOP: joint limit"))
                .await
        );
        if s.log_text().contains("STOP: joint limit") {
            break;
        }
    }
    assert!(
        s.wait_log(|t| t.contains("STOP: joint limit: q1")).await,
        "{}",
        s.log_text()
    );
    let q1 = s.rig.plant().joints()[0];
    assert!(
        q1 >= config.motors.q_min[0] - 1e-9,
        "q1 = {q1} crossed the limit"
    );
    let (_, console, _, _, _dir) = s.quit().await;
    assert_eq!(console.app.mode, Mode::Stopped);
}

/// Every worker the runtime starts, by the name its failures carry.
const WORKERS: [&str; 5] = ["capture", "detect", "control", "motors", "watchdog"];

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_5_a_failing_worker_latches_stop_with_its_name_and_ends_the_console() {
    for name in WORKERS {
        for (fault, what) in [
            (WorkerFault::PanicIn(name.into()), "panicked"),
            (WorkerFault::ExitIn(name.into()), "exited unexpectedly"),
        ] {
            let s = start_with(&fast_config(), Some(fault));
            let (exit, console) = tokio::time::timeout(WAIT, s.handle)
                .await
                .expect("the console ended by itself")
                .expect("console task");
            let expected = format!("worker {name} {what}");
            let Exit::WorkerFailed(reason) = &exit else {
                panic!("{name}: ended with {exit:?}");
            };
            assert!(reason.starts_with(&expected), "{reason}");
            assert_eq!(exit_code(&exit), EXIT_PANIC);
            assert!(console.runtime.latch.is_stopped());
            assert_eq!(console.app.mode, Mode::Stopped);
            // Even with the motor thread dead, the stop reached the motors.
            assert!(
                s.rig
                    .events()
                    .iter()
                    .any(|e| e.kind == MotorEventKind::Stop),
                "{name}: no stop reached the motors"
            );
            let log = std::fs::read_to_string(&s.log).expect("run log");
            assert!(
                log.contains(&expected),
                "{name}: not in the run log:\n{log}"
            );
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_6_pasted_text_and_bursts_of_keys_never_arm_or_move() {
    let mut s = start(&fast_config());
    // A bracketed paste is one event: shown, recorded, nothing else.
    let _ = s.keys.unbounded_send(Ok(Event::Paste("Rya2222".into())));
    assert!(
        s.wait_log(|t| t.contains("paste ignored (7 characters)"))
            .await
    );
    // Without bracketed paste the same text arrives as a burst of keys:
    // the confirmation in it is refused, so nothing after it can arm.
    for k in ["R", "y", "a", "2", "2", "2", "2"] {
        s.press(k);
    }
    assert!(
        s.wait_log(|t| t.contains("confirmation ignored")).await,
        "{}",
        s.log_text()
    );
    assert!(!s.log_text().contains("armed"), "{}", s.log_text());
    assert!(
        !s.rig
            .events()
            .iter()
            .any(|e| matches!(e.kind, MotorEventKind::Move(_))),
        "pasted text moved a motor"
    );
    // Typed by a person, the same keys work.
    s.press("esc");
    s.arm();
    assert!(s.wait_mode(Mode::Idle).await, "a typed R, y, a arms");
    let (_, console, _, _, _dir) = s.quit().await;
    assert_eq!(console.app.mode, Mode::Stopped);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_7_stop_reaches_the_motors_while_the_motor_thread_is_blocked() {
    let mut s = start(&fast_config());
    s.arm();
    assert!(s.wait_mode(Mode::Idle).await);
    // From now on every motor call blocks for a minute: the motor thread
    // is stuck in its next status poll when the STOP comes.
    let blocked = Duration::from_secs(60);
    s.rig.faults().link_delay = blocked;
    tokio::time::sleep(Duration::from_millis(200)).await;
    let sent = s.press("space");
    assert!(
        s.wait_log(|_| moves_after_stop(&s.rig, sent).0.is_some())
            .await
    );
    let (stop, _) = moves_after_stop(&s.rig, sent);
    let latency = stop.expect("stop") - sent;
    assert!(
        latency < blocked,
        "the stop waited for the blocked motor thread"
    );
    println!(
        "blocked motor thread: key -> motor stop {:.3} ms ({})",
        latency.as_secs_f64() * 1e3,
        build_kind()
    );
}

/// A key that only other modes bind says where it works instead of doing
/// nothing unseen (found on grbl-sim, 2026-12-24: `i` while jogging).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_key_bound_only_in_other_modes_says_where_it_works() {
    let config = fast_config();
    let mut s = start(&config);
    s.arm();
    assert!(s.wait_mode(Mode::Idle).await, "no IDLE after arming");
    s.press("2");
    assert!(s.wait_mode(Mode::Jog).await, "no JOG after a jog key");
    s.press("i");
    s.press("i"); // said once: a burst of keys must not flood the log
    let (_, console, ..) = s.quit().await;
    let log: Vec<&String> = console.app.log.iter().collect();
    let said = "i does nothing in JOG; it works in IDLE (initialise the Jacobian), \
                DONE (initialise the Jacobian again), FAILED (initialise the Jacobian again)";
    assert_eq!(log.iter().filter(|l| **l == said).count(), 1, "{log:?}");
    assert!(
        !log.iter().any(|l| l.contains("initialising the Jacobian")),
        "{log:?}"
    );
}

/// Safety invariant 1: a held jog key must not pile up motion for after it
/// is let go. A terminal repeats a held key faster than a jog moves; the
/// repeats used to queue (up to 16 commands) and the robot went on jogging
/// for seconds after the last press. Now at most
/// `runtime::control::MAX_JOGS_IN_FLIGHT` (2) jogs are on their way: with
/// every motor call taking 150 ms, 12 quick presses make at most 2 moves
/// (5 within 5 s, and more after, without the bound).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_1_a_burst_of_jog_keys_moves_at_most_the_jogs_in_flight() {
    let s = armed_on_a_slow_link(Duration::from_millis(150)).await;
    let since = Instant::now();
    for _ in 0..12 {
        s.press("2");
    }
    // Long enough for 12 queued jogs to have started (each >= 300 ms).
    tokio::time::sleep(Duration::from_secs(5)).await;
    let moves = moves_since(&s.rig, since);
    println!("burst: {moves} moves");
    // One moving and one waiting, whatever the constant says.
    assert!((1..=2).contains(&moves), "{moves} moves for 12 presses");
    s.rig.faults().link_delay = Duration::ZERO;
    // The count comes back down: jogging works again afterwards.
    s.press("2");
    assert!(
        s.wait_log(|_| moves_since(&s.rig, since) > moves).await,
        "a jog after the burst"
    );
    let _ = s.quit().await;
}

/// A jog asked for before a STOP must never move after it, even when the
/// operator clears the STOP and arms again while that jog is still on its
/// way. On a slow link (every motor call 400 ms here) `R y a` (~0.2 s)
/// comes back before the motor thread looks at the latch again: the jog
/// in flight then left the process after the re-arm, and so did the one
/// waiting behind it (this test failed with 1 move). Now every move
/// carries the count of STOPs it was asked under, and a STOP since refuses
/// it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_1_a_jog_from_before_a_stop_never_moves_after_the_stop_is_cleared() {
    let mut s = armed_on_a_slow_link(Duration::from_millis(400)).await;
    s.press("2");
    s.press("2");
    tokio::time::sleep(Duration::from_millis(50)).await;
    let rearmed = stop_and_rearm(&mut s).await;
    // Long enough for both jogs to have left on the slow link.
    tokio::time::sleep(Duration::from_secs(4)).await;
    let moves = moves_since(&s.rig, rearmed);
    assert_eq!(moves, 0, "{moves} moves after the re-arm, none asked for");
    // A jog asked for after the re-arm moves.
    s.rig.faults().link_delay = Duration::ZERO;
    s.press("2");
    assert!(
        s.wait_log(|_| moves_since(&s.rig, rearmed) == 1).await,
        "a jog after the re-arm"
    );
    let _ = s.quit().await;
}

/// Disarming while a jog moves ends that jog and the one waiting behind
/// it: the status bar says DISARMED, so nothing may go on moving, and
/// arming again at once must not bring them back.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_1_disarming_ends_the_jogs_on_their_way() {
    let mut s = armed_on_a_slow_link(Duration::from_millis(400)).await;
    s.press("2");
    s.press("2");
    tokio::time::sleep(Duration::from_millis(50)).await;
    let disarmed = s.press("d");
    assert!(s.wait_mode(Mode::Disarmed).await);
    s.press("a");
    assert!(s.wait_mode(Mode::Idle).await);
    tokio::time::sleep(Duration::from_secs(4)).await;
    let (stop, moves) = moves_after_stop(&s.rig, disarmed);
    assert!(stop.is_some(), "the motors were not told to stop");
    assert_eq!(moves, 0, "{moves} moves after the disarm's stop");
    assert!(!s.log_text().contains("STOP: "), "a disarm is not a STOP");
    let _ = s.quit().await;
}

/// A disarm whose stop the motors refuse (the link died) cannot promise
/// that nothing moves: it trips the STOP instead of showing DISARMED.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_2_a_disarm_whose_stop_fails_latches_the_stop() {
    // The motor thread is inside a slow call that began before the link
    // died, so no poll fails while armed: the disarm's stop is the first
    // call to meet the dead link.
    let mut s = armed_on_a_slow_link(Duration::from_millis(400)).await;
    s.press("2");
    tokio::time::sleep(Duration::from_millis(50)).await;
    s.rig.faults().link_down = true;
    s.press("d");
    assert!(
        s.wait_mode(Mode::Stopped).await,
        "the failed stop latched nothing"
    );
    assert!(
        s.wait_log(|t| t.contains("motor stop on disarm failed"))
            .await,
        "{}",
        s.log_text()
    );
    s.rig.faults().link_down = false;
    s.rig.faults().link_delay = Duration::ZERO;
    let _ = s.quit().await;
}

/// The same for a job: a Jacobian initialisation that a STOP ended must
/// not go on once the STOP is cleared and the console armed again before
/// the control task looked (its six moves are a job, not queued jogs).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_1_an_initialisation_stopped_does_not_resume_after_the_stop_is_cleared() {
    let mut s = armed_on_a_slow_link(Duration::from_millis(400)).await;
    s.press("i");
    tokio::time::sleep(Duration::from_millis(50)).await;
    let rearmed = stop_and_rearm(&mut s).await;
    tokio::time::sleep(Duration::from_secs(4)).await;
    let moves = moves_since(&s.rig, rearmed);
    assert_eq!(
        moves,
        0,
        "{moves} init moves after the re-arm: {}",
        s.log_text()
    );
    let _ = s.quit().await;
}

/// A held arrow key while servoing on a slow link must not fill the
/// control queue: its repeats used to queue one command each (16 at most),
/// and the pause after them was refused, so the robot went on servoing
/// while the console showed IDLE (this test failed that way: "the runtime
/// never paused"). Now the target waits in place (only the latest counts),
/// the pause gets through, and a command the queue still refused would
/// trip the STOP.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_1_a_pause_after_a_held_arrow_key_stops_the_servo() {
    let mut config = fast_config();
    config.servo.eta_px = 2.0; // a slow approach: still servoing below
    config.safety.link_timeout_ms = 10_000;
    let mut s = start(&config);
    s.arm_and_initialise().await;
    s.press("s");
    assert!(
        s.wait_log(|t| count(t, "\nstep,") >= 2).await,
        "servo did not step"
    );
    // Slow motor calls, and time for the control task to be inside a
    // servo step's move, waiting on them, when the keys come.
    s.rig.faults().link_delay = Duration::from_millis(400);
    tokio::time::sleep(Duration::from_millis(500)).await;
    for _ in 0..40 {
        s.press("left");
    }
    s.press("s");
    assert!(s.wait_mode(Mode::Idle).await, "the app paused");
    assert!(
        s.wait_log(|t| t.contains("servo paused")).await,
        "the runtime never paused: {}",
        s.log_text()
    );
    s.rig.faults().link_delay = Duration::ZERO;
    tokio::time::sleep(Duration::from_secs(1)).await;
    let log = s.log_text();
    assert!(!log.contains("control queue full"), "{log}");
    let after = log.split("servo paused").nth(1).unwrap_or_default();
    assert!(count(after, "\nstep,") <= 1, "servo steps after the pause");
    let (_, mut console, ..) = s.quit().await;
    let snap = console.runtime.snapshot();
    assert_eq!(
        snap.refused_commands, 0,
        "the control queue refused commands"
    );
    let target = snap.control.target;
    let shown = console.app.target;
    assert!(
        target.is_some_and(|t| (t.x - shown[0]).abs() < 1e-9 && (t.y - shown[1]).abs() < 1e-9),
        "runtime target {target:?}, console {shown:?}"
    );
}

/// A feed that goes on delivering one image (an endoscope processor's
/// freeze button, a capture card repeating its last frame) shows the marker
/// standing still whatever the motors do. Until 2026-12-24 the servo drove
/// on blind, to the joint limits; now the STOP trips once the image after
/// `safety.frozen_camera_moves` moves in a row was the one before.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invariant_2_a_camera_frozen_while_servoing_trips_the_stop() {
    let mut config = fast_config();
    config.servo.eta_px = 2.0;
    let limit = config.safety.frozen_camera_moves;
    let mut s = start(&config);
    s.servoing_towards_a_moved_target().await;
    let frozen_at = Instant::now();
    s.rig.faults().frozen_camera = true;
    assert!(
        s.wait_log(|t| t.contains("STOP: camera frozen: the same image after"))
            .await,
        "{}",
        s.log_text()
    );
    let blind = moves_since(&s.rig, frozen_at);
    let (_, console, rig, _, _dir) = s.quit().await;
    assert_eq!(console.app.mode, Mode::Stopped);
    // The move on its way at the freeze, the one whose image was the last
    // live one, then `limit` moves after the same image.
    assert!(
        blind <= limit as usize + 2,
        "{blind} moves after the freeze"
    );
    assert!(rig.events().iter().any(|e| e.kind == MotorEventKind::Stop));
}

/// The initialisation needs no frozen-feed check of its own: on a frozen
/// image its first jog moves the marker 0 px, under the noise floor, and
/// it refuses there, after that joint's jog out and back at most.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_camera_frozen_before_the_initialisation_makes_it_refuse_at_the_first_joint() {
    let config = fast_config();
    let mut s = start(&config);
    s.arm();
    assert!(s.wait_mode(Mode::Idle).await, "not armed");
    s.rig.faults().frozen_camera = true;
    let frozen_at = Instant::now();
    s.press("i");
    assert!(
        s.wait_log(|t| t.contains("init failed: moving q1 by"))
            .await,
        "{}",
        s.log_text()
    );
    assert!(s.log_text().contains("moved the marker only 0.00 px"));
    let moves = moves_since(&s.rig, frozen_at);
    let (_, _, _, _, _dir) = s.quit().await;
    assert!(moves <= 2, "{moves} init moves on a frozen image");
}
