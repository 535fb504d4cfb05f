//! The console's runtime: capture, detect, control and motor threads (their
//! work blocks: OpenCV, PSO, serial) plus the supervisor task on tokio, and
//! the channels between them.
//!
//! Each task publishes its latest value on a `watch` and fills bounded ring
//! buffers for the charts; commands travel on bounded queues that refuse,
//! never block, when full. The STOP travels on its own channel
//! ([`safety::StopLatch`]) straight to the motor thread.

pub mod api;
pub mod capture;
pub mod control;
pub mod detect;
pub mod frozen_feed;
pub mod motors;
pub mod rig;
pub mod safety;
pub mod supervisor;
pub mod telemetry;
pub mod workers;

pub use crate::record::SharedLog;
pub use rig::{RigParts, SimFrames};
pub use telemetry::EventSink;

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use tokio::sync::{mpsc, watch};

use crate::config::Config;
use crate::hw::{AtJointLimit, LimitedMotors, RigKind};
use crate::record::RunLog;
use api::{Command, RuntimeEvent};

use control::{ControlCmd, ControlTask};
use safety::{Heartbeat, StopLatch};
use telemetry::{
    CaptureStats, ControlTelemetry, MotorTelemetry, Observation, RateWindow, Ring, Snapshot,
    Thumbnail,
};
use workers::{WorkerFailure, Workers};

/// Points kept in the chart ring buffers.
const HISTORY: usize = 600;
/// The loop rate shown is measured over this recent window, so a stall
/// shows at once instead of being averaged away since the start.
const RATE_WINDOW: Duration = Duration::from_secs(2);

/// The running tasks and the handles the UI needs.
pub struct Runtime {
    pub latch: StopLatch,
    pub heartbeat: Heartbeat,
    pub events: mpsc::Receiver<RuntimeEvent>,
    /// The first worker failure (safety invariant 5); the UI ends on it.
    pub failures: watch::Receiver<Option<WorkerFailure>>,
    workers: Workers,
    control_tx: SyncSender<ControlCmd>,
    observations: watch::Receiver<Observation>,
    motors: watch::Receiver<MotorTelemetry>,
    control: watch::Receiver<ControlTelemetry>,
    thumbnail: watch::Receiver<Option<Thumbnail>>,
    error_ring: Ring,
    cond_ring: Ring,
    capture_stats: Arc<CaptureStats>,
    log: SharedLog,
    quit: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    refused: AtomicU64,
    jogs: control::JogsInFlight,
    law: control::Latest<crate::config::LawName>,
    target: control::Latest<[f64; 2]>,
    kind: RigKind,
    frame_rate: RateWindow,
}

impl Runtime {
    /// Starts every task under supervision. Must be called inside a tokio
    /// runtime (the watchdog is a tokio task). The latch starts set and is
    /// wired to the driver's thread-safe stopper, so a trip reaches the wire
    /// at once, whatever the motor thread is doing (safety invariant 7).
    pub fn start(config: &Config, parts: RigParts, log: SharedLog) -> Result<Runtime> {
        let (latch, stop_rx) = StopLatch::new();
        if let Some(stopper) = parts.motors.stopper() {
            latch.connect_stopper(stopper);
        }
        let heartbeat = Heartbeat::new();
        heartbeat.beat();
        let quit = Arc::new(AtomicBool::new(false));
        let (ev_tx, ev_rx) = mpsc::channel(256);
        let sink = EventSink::new(ev_tx);
        let (obs_tx, obs_rx) = watch::channel(Observation::default());
        let (thumb_tx, thumb_rx) = watch::channel(None);
        let (mot_tx, mot_rx) = watch::channel(MotorTelemetry::default());
        let (ctl_tx, ctl_rx) = watch::channel(ControlTelemetry::default());
        let (frame_tx, frame_rx) = sync_channel(1);
        let (move_tx, move_rx) = sync_channel(4);
        let (cmd_tx, cmd_rx) = sync_channel(16);
        let jogs = control::JogsInFlight::default();
        let (law, target) = (control::Latest::default(), control::Latest::default());
        let error_ring = Ring::new(HISTORY);
        let cond_ring = Ring::new(HISTORY);
        let stats = Arc::new(CaptureStats::default());
        let workers = Workers::new(latch.clone(), log.clone(), quit.clone(), parts.fault);

        let limits = config.motors.step_limits();
        let motor_name = parts.motors.describe();
        let camera_name = parts.camera.describe();
        let mut threads = vec![
            motors::MotorTask {
                motors: LimitedMotors::new(parts.motors, limits, AtJointLimit::Refuse),
                move_timeout: motors::move_timeout(config.motors.step_duration_s),
                latch: latch.clone(),
                stop_rx,
                cmd_rx: move_rx,
                telemetry: mot_tx,
                events: sink.clone(),
                log: log.clone(),
            }
            .spawn(&workers)
            .context("starting the motor thread")?,
        ];
        threads.push(
            detect::DetectTask {
                detector: parts.detector,
                frames: frame_rx,
                out: obs_tx,
                thumbnail: thumb_tx,
            }
            .spawn(&workers)
            .context("starting the detect thread")?,
        );
        threads.push(
            capture::CaptureTask {
                camera: parts.camera,
                period: Duration::try_from_secs_f64(1.0 / config.camera.fps).map_err(|_| {
                    anyhow::anyhow!("camera.fps = {} gives no frame period", config.camera.fps)
                })?,
                settle_frames: config.camera.settle_frames as usize,
                out: frame_tx,
                stats: stats.clone(),
                events: sink.clone(),
                quit: quit.clone(),
            }
            .spawn(&workers)
            .context("starting the capture thread")?,
        );
        threads.push(
            ControlTask {
                config: config.clone(),
                cmd_rx,
                observations: obs_rx.clone(),
                motor_state: mot_rx.clone(),
                motor_tx: move_tx,
                latch: latch.clone(),
                telemetry: ctl_tx,
                error_ring: error_ring.clone(),
                cond_ring: cond_ring.clone(),
                events: sink.clone(),
                log: log.clone(),
                quit: quit.clone(),
                jogs: jogs.clone(),
                law: law.clone(),
                target: target.clone(),
            }
            .spawn(&workers)
            .context("starting the control thread")?,
        );
        let sup = supervisor::Supervisor {
            safety: config.safety.clone(),
            latch: latch.clone(),
            heartbeat: heartbeat.clone(),
            observations: obs_rx.clone(),
            motors: mot_rx.clone(),
            control: ctl_rx.clone(),
        };
        workers.spawn_task("watchdog", sup.run(quit.clone()));
        log.event(
            "STOPPED",
            &format!(
                "console started on the {} rig ({}; camera {}); STOP latched (safe start)",
                parts.kind.label(),
                motor_name,
                camera_name
            ),
        );
        Ok(Runtime {
            latch,
            heartbeat,
            events: ev_rx,
            failures: workers.failures(),
            workers,
            control_tx: cmd_tx,
            observations: obs_rx,
            motors: mot_rx,
            control: ctl_rx,
            thumbnail: thumb_rx,
            error_ring,
            cond_ring,
            capture_stats: stats,
            log,
            quit,
            threads,
            refused: AtomicU64::new(0),
            jogs,
            law,
            target,
            kind: parts.kind,
            frame_rate: RateWindow::new(RATE_WINDOW),
        })
    }

    /// The supervisor of this runtime's workers (the console's panic hook
    /// reports panics of threads it did not start, e.g. a driver's link
    /// thread, through it).
    pub fn workers(&self) -> Workers {
        self.workers.clone()
    }

    /// Follows what the motor task reports (position, link state).
    pub fn motor_telemetry(&self) -> watch::Receiver<MotorTelemetry> {
        self.motors.clone()
    }

    /// Trips the STOP (the input path calls this first, before the app).
    pub fn stop(&self, reason: &str) {
        self.latch.trip(reason);
    }

    fn control(&self, cmd: ControlCmd) {
        self.send_control(cmd);
    }

    /// Sends `cmd` to the control task; false when its queue refused it.
    /// A refused command (a pause, a new target) would leave the robot
    /// doing what the console no longer shows, so it trips the STOP. Jogs
    /// and the latest target and law are bounded before they get here, so
    /// a held key cannot fill the queue.
    fn send_control(&self, cmd: ControlCmd) -> bool {
        match self.control_tx.try_send(cmd) {
            Ok(()) => true,
            Err(e) => {
                let why = match &e {
                    TrySendError::Full(c) => {
                        format!("control queue full: {c:?} could not be delivered")
                    }
                    TrySendError::Disconnected(c) => {
                        format!("control task gone: {c:?} could not be delivered")
                    }
                };
                self.refused.fetch_add(1, Ordering::Relaxed);
                tracing::warn!("{why}");
                self.latch.trip(&why);
                false
            }
        }
    }

    /// Leaves `value` for the control task, sending it word only when no
    /// earlier value is still waiting there (a held key updates it in place).
    fn send_latest<T>(&self, slot: &control::Latest<T>, value: T, cmd: ControlCmd) {
        if slot.offer(value) && !self.send_control(cmd) {
            slot.take();
        }
    }

    /// A jog, unless [`control::MAX_JOGS_IN_FLIGHT`] are already on their
    /// way: a held key's repeats must not pile up motion for after it is
    /// let go.
    fn jog(&self, dq: crate::units::JointVector) {
        let jog = ControlCmd::Jog(dq, self.latch.epoch_for_motion());
        if self.jogs.try_enter() && !self.send_control(jog) {
            self.jogs.leave();
        }
    }

    /// Carries out one app command.
    pub fn apply(&self, cmd: &Command, mode: &str) {
        match cmd {
            Command::Stop(reason) => self.stop(reason),
            Command::ClearStop => {
                self.latch.clear_confirmed();
                self.log.event("DISARMED", "STOP cleared by the operator");
            }
            Command::Arm => match self.latch.arm() {
                Ok(()) => self.log.event("IDLE", "armed"),
                Err(e) => self.log.event(mode, &e),
            },
            Command::Disarm => {
                self.latch.disarm();
                self.log.event("DISARMED", "disarmed");
            }
            Command::Jog(dq) => self.jog(*dq),
            Command::InitJacobian => self.control(ControlCmd::Init(self.latch.epoch_for_motion())),
            Command::ServoStart(l) => {
                self.control(ControlCmd::ServoStart(*l, self.latch.epoch_for_motion()));
            }
            Command::ServoPause => self.control(ControlCmd::Pause),
            Command::SetLaw(l) => self.send_latest(&self.law, *l, ControlCmd::LawChanged),
            Command::SetTarget(t) => {
                self.send_latest(&self.target, *t, ControlCmd::TargetChanged);
            }
            Command::Record(on) => {
                self.log.set_enabled(*on);
                self.log
                    .event(mode, if *on { "recording on" } else { "recording off" });
            }
            Command::Quit => self.log.event(mode, "quit"),
        }
    }

    /// Records an event row.
    pub fn record_event(&self, mode: &str, text: &str) {
        self.log.event(mode, text);
    }

    /// The run log itself: whether it fails to write (a full disk), also
    /// after [`Self::shutdown`], whose own STOP row may be the one lost.
    pub fn run_log(&self) -> SharedLog {
        self.log.clone()
    }

    /// Something changed since the last call (for redraw-on-change).
    pub fn changed(&mut self) -> bool {
        let a = self.observations.has_changed().unwrap_or(false);
        let b = self.motors.has_changed().unwrap_or(false);
        let c = self.control.has_changed().unwrap_or(false);
        let d = self.thumbnail.has_changed().unwrap_or(false);
        a || b || c || d
    }

    /// Copies out everything the UI draws.
    pub fn snapshot(&mut self) -> Snapshot {
        let motors = self.motors.borrow_and_update().clone();
        let frames = self.capture_stats.frames();
        Snapshot {
            rig: self.kind,
            observation: self.observations.borrow_and_update().clone(),
            link_age_ms: motors
                .last_ok
                .map(|t| u64::try_from(t.elapsed().as_millis()).unwrap_or(u64::MAX)),
            motors,
            control: self.control.borrow_and_update().clone(),
            thumbnail: self.thumbnail.borrow_and_update().clone(),
            error_history: self.error_ring.values(),
            cond_history: self.cond_ring.values(),
            frames,
            dropped_frames: self.capture_stats.dropped(),
            loop_hz: self.frame_rate.rate(Instant::now(), frames),
            record_path: self.log.path(),
            record_failure: self.log.failure(),
            refused_commands: self.refused.load(Ordering::Relaxed),
        }
    }

    /// Stops the motors and ends every task; waits up to `timeout` for them.
    pub fn shutdown(mut self, timeout: Duration) {
        self.latch.trip("console shut down");
        self.quit.store(true, Ordering::SeqCst);
        let deadline = Instant::now().checked_add(timeout);
        // Dropping the command senders ends the control and motor loops.
        let threads = std::mem::take(&mut self.threads);
        drop(self);
        for t in threads {
            while !t.is_finished() && deadline.is_none_or(|d| Instant::now() < d) {
                std::thread::sleep(Duration::from_millis(2));
            }
            if t.is_finished() {
                let _ = t.join();
            }
        }
    }
}

impl Drop for Runtime {
    /// The workers end when their channels close; setting quit first tells
    /// their supervisor that this end is asked for, not a failure.
    fn drop(&mut self) {
        self.quit.store(true, Ordering::SeqCst);
    }
}

/// Opens the run log under the configured directory, when enabled.
pub fn open_run_log(config: &Config, dir_override: Option<&Path>) -> Result<SharedLog> {
    if !config.record.enabled {
        return Ok(SharedLog::none());
    }
    let dir = dir_override.unwrap_or(&config.record.dir);
    let stamp = chrono_free_stamp();
    Ok(SharedLog::new(Some(RunLog::create(dir, &stamp)?)))
}

/// A sortable UTC timestamp (YYYYMMDD-HHMMSS) without a date crate.
fn chrono_free_stamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // Civil-from-days (H. Hinnant).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}-{}",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60,
        std::process::id()
    )
}
