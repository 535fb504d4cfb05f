//! The control task, on its own thread (a PSO run may take a while and must
//! not hold anything else up). It turns operator commands into jogs, the
//! Jacobian initialisation (servo/init.rs) and servo steps (servo::Servo),
//! one move at a time: command a move, wait for the motor task's reply, then
//! wait for a frame grabbed after the move finished before the next step.
//!
//! It never talks to the motors directly and never reads the plant: moves go
//! to the motor task, which refuses them unless armed and not stopped.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tokio::sync::watch;

use super::api::RuntimeEvent;
use crate::config::{Config, LawName};
use crate::servo::{
    self, FailReason, InitResult, Jacobian, JacobianInit, Pixel, Servo, StepStatus,
};
use crate::trace::StepRecord;
use crate::units::JointVector;

use super::frozen_feed::FrozenFeed;
use super::motors::{MoveCmd, MoveError, MoveResult};
use super::safety::{StopEpoch, StopLatch};
use super::telemetry::{Activity, ControlTelemetry, MotorTelemetry, Observation, Ring};
use super::workers::Workers;
use super::{EventSink, SharedLog};
use crate::locks::lock;

/// Said when jo-robust's re-measurement makes a jog again longer.
fn jog_repeated_text(joint: usize, factor: f64) -> String {
    format!(
        "{}'s jog left the marker still (held by friction?): jogging it again at {factor}x",
        crate::units::JOINT_NAMES[joint]
    )
}

/// At most this many jogs are sent to the control task and not finished:
/// one moving and one waiting. A held jog key repeats faster than a jog
/// moves, so without a bound its repeats queued up (16 commands) and the
/// robot went on jogging for seconds after the key was let go (10 coarse
/// jogs for 20 presses on the mock; on grbl-sim about a second each). With
/// it, a held key still jogs without a gap, and motion ends within one jog
/// of the last press; the repeats in between are dropped.
pub const MAX_JOGS_IN_FLIGHT: usize = 2;

/// The count of jogs in flight, shared by the runtime (which sends them)
/// and the control task (which finishes them).
#[derive(Debug, Clone, Default)]
pub struct JogsInFlight(Arc<AtomicUsize>);

impl JogsInFlight {
    /// Counts one more jog in, unless [`MAX_JOGS_IN_FLIGHT`] are already in
    /// flight: then false, and the jog must not be sent.
    pub fn try_enter(&self) -> bool {
        self.0
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| {
                (n < MAX_JOGS_IN_FLIGHT).then_some(n + 1)
            })
            .is_ok()
    }

    /// One jog finished, failed, or was never sent.
    pub fn leave(&self) {
        let _ = self
            .0
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| n.checked_sub(1));
    }
}

/// A value of which the control task needs only the latest (the target, the
/// law): a held key's repeats update it in place instead of queueing one
/// command each, so they cannot fill the queue that carries pause and the
/// other commands (a full queue trips the STOP, see `Runtime`).
#[derive(Debug)]
pub struct Latest<T>(Arc<Mutex<Option<T>>>);

impl<T> Default for Latest<T> {
    fn default() -> Self {
        Self(Arc::new(Mutex::new(None)))
    }
}

impl<T> Clone for Latest<T> {
    fn clone(&self) -> Self {
        Self(Arc::clone(&self.0))
    }
}

impl<T> Latest<T> {
    /// Stores `value`; true when none was waiting, so that a command must
    /// go out for the control task to fetch it.
    pub fn offer(&self, value: T) -> bool {
        lock(&self.0).replace(value).is_none()
    }

    /// The waiting value, taken out.
    pub fn take(&self) -> Option<T> {
        lock(&self.0).take()
    }
}

/// What the control task is asked to do.
#[derive(Debug, Clone, PartialEq)]
pub enum ControlCmd {
    /// Each command that moves carries the epoch the operator asked in: a
    /// STOP since refuses its motion ([`StopEpoch`]).
    Jog(JointVector, StopEpoch),
    Init(StopEpoch),
    ServoStart(LawName, StopEpoch),
    Pause,
    /// A new law waits in [`ControlTask::law`].
    LawChanged,
    /// A new target waits in [`ControlTask::target`].
    TargetChanged,
}

enum Job {
    None,
    Init {
        init: Box<JacobianInit>,
        applied: Option<JointVector>,
        since: Instant,
        epoch: StopEpoch,
    },
    Servo {
        servo: Box<Servo>,
        applied: JointVector,
        since: Instant,
        rows: Vec<StepRecord>,
        epoch: StopEpoch,
    },
}

impl Job {
    /// The epoch a running job was asked for in (none when idle).
    fn epoch(&self) -> Option<StopEpoch> {
        match self {
            Job::None => None,
            Job::Init { epoch, .. } | Job::Servo { epoch, .. } => Some(*epoch),
        }
    }
}

pub struct ControlTask {
    pub config: Config,
    pub cmd_rx: Receiver<ControlCmd>,
    pub observations: watch::Receiver<Observation>,
    pub motor_state: watch::Receiver<MotorTelemetry>,
    pub motor_tx: SyncSender<MoveCmd>,
    pub latch: StopLatch,
    pub telemetry: watch::Sender<ControlTelemetry>,
    pub error_ring: Ring,
    pub cond_ring: Ring,
    pub events: EventSink,
    pub log: SharedLog,
    pub quit: Arc<AtomicBool>,
    /// Counted in by the runtime as it sends a jog, out here as it ends.
    pub jogs: JogsInFlight,
    /// The operator's latest law and target (pixels), set by the runtime.
    pub law: Latest<LawName>,
    pub target: Latest<[f64; 2]>,
}

impl ControlTask {
    pub fn spawn(self, workers: &Workers) -> std::io::Result<JoinHandle<()>> {
        workers.spawn("control", self, Self::run)
    }

    /// Runs until quit (or until the runtime drops its command sender).
    fn run(&mut self) -> Result<(), String> {
        let mut state = ControlState {
            job: Job::None,
            jacobian: None,
            displacement_noise_px2: None,
            law: self.config.servo.law,
            target: Pixel::new(
                self.config.servo.target_px[0],
                self.config.servo.target_px[1],
            ),
            rng: ChaCha8Rng::seed_from_u64(self.config.plant.seed),
            step_times: Vec::new(),
            feed: FrozenFeed::new(self.config.safety.frozen_camera_moves),
        };
        self.telemetry.send_modify(|t| {
            t.law = state.law.key().to_string();
            t.target = Some(state.target);
            t.init_progress = (0, 6);
        });
        while !self.quit.load(Ordering::Relaxed) {
            // A STOP ends the job, even one cleared again before this look.
            let stopped_since = |e| self.latch.is_stopped() || self.latch.epoch() != e;
            if state.job.epoch().is_some_and(stopped_since) {
                state.job = Job::None;
                self.events.log("control: job aborted by STOP".into());
                self.set_activity(Activity::Idle);
            }
            match self.cmd_rx.recv_timeout(Duration::from_millis(2)) {
                Ok(cmd) => self.on_command(&mut state, cmd),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return Ok(()),
            }
            self.advance(&mut state);
        }
        Ok(())
    }

    fn set_activity(&self, a: Activity) {
        self.telemetry.send_modify(|t| t.activity = a);
    }

    fn on_command(&self, st: &mut ControlState, cmd: ControlCmd) {
        match cmd {
            ControlCmd::Jog(dq, epoch) => {
                st.job = Job::None;
                self.set_activity(Activity::Jog);
                match self.move_and_wait(&dq, epoch) {
                    Ok((applied, _)) => {
                        self.telemetry.send_modify(|t| t.last_dq = applied);
                        // The estimate no longer describes this configuration
                        // exactly, but stays usable; Broyden keeps refining it.
                        self.events.send(RuntimeEvent::JogDone);
                    }
                    Err(e) => self.events.log(format!("jog: {e}")),
                }
                self.jogs.leave();
                self.set_activity(Activity::Idle);
            }
            ControlCmd::Init(epoch) => {
                st.job = Job::Init {
                    init: Box::new(JacobianInit::new(&self.config.servo)),
                    applied: None,
                    since: Instant::now(),
                    epoch,
                };
                self.log.event("INIT", "Jacobian initialisation started");
                self.set_activity(Activity::Init);
            }
            ControlCmd::ServoStart(law, epoch) => {
                st.law = law;
                let Some(j) = st.jacobian else {
                    self.events.send(RuntimeEvent::ServoFailed(
                        "no Jacobian: initialise first".into(),
                    ));
                    return;
                };
                let s = new_servo(&self.config, law, j, st.target, st.displacement_noise_px2);
                st.feed.reset();
                self.error_ring.clear();
                self.cond_ring.clear();
                st.step_times.clear();
                st.job = Job::Servo {
                    servo: Box::new(s),
                    applied: JointVector::zeros(),
                    since: Instant::now(),
                    rows: Vec::new(),
                    epoch,
                };
                self.log
                    .event("SERVO", &format!("servo started: {}", law.key()));
                self.telemetry.send_modify(|t| {
                    t.activity = Activity::Servo;
                    t.law = law.key().to_string();
                    t.step = 0;
                });
            }
            ControlCmd::Pause => {
                if let Job::Servo { servo, .. } = &st.job {
                    st.jacobian = Some(*servo.jacobian());
                }
                st.job = Job::None;
                self.log.event("IDLE", "servo paused");
                self.set_activity(Activity::Idle);
            }
            ControlCmd::LawChanged => {
                let Some(law) = self.law.take() else { return };
                st.law = law;
                let (target, noise) = (st.target, st.displacement_noise_px2);
                if let Job::Servo { servo, .. } = &mut st.job {
                    **servo = new_servo(&self.config, law, *servo.jacobian(), target, noise);
                }
                self.telemetry
                    .send_modify(|t| t.law = law.key().to_string());
            }
            ControlCmd::TargetChanged => {
                let Some([u, v]) = self.target.take() else {
                    return;
                };
                st.target = Pixel::new(u, v);
                if let Job::Servo { servo, .. } = &mut st.job {
                    servo.set_target(st.target);
                }
                self.telemetry.send_modify(|t| t.target = Some(st.target));
            }
        }
    }

    /// The latest observation if it was grabbed after `since`.
    fn fresh(&self, since: Instant) -> Option<Observation> {
        let o = self.observations.borrow();
        o.grabbed_at.filter(|t| *t > since).map(|_| o.clone())
    }

    fn advance(&self, st: &mut ControlState) {
        match &mut st.job {
            Job::None => {}
            Job::Init {
                init,
                applied,
                since,
                epoch,
            } => {
                if init.wants_observation() {
                    let Some(obs) = self.fresh(*since) else {
                        return;
                    };
                    match applied.take() {
                        Some(a) => init.observe_applied(&a, obs.marker),
                        None => init.observe(obs.marker),
                    }
                    // Each of a pose's `init_frames_per_pose` observations
                    // is a frame of its own.
                    if let Some(t) = obs.grabbed_at {
                        *since = t;
                    }
                    if init.wants_observation() {
                        return;
                    }
                }
                if let Some(dq) = init.next_move() {
                    match self.move_and_wait(&dq, *epoch) {
                        Ok((a, _)) => {
                            *applied = Some(a);
                            *since = Instant::now();
                            let (done, all) = init.progress();
                            self.telemetry
                                .send_modify(|t| t.init_progress = (done, all));
                        }
                        Err(e) => {
                            st.job = Job::None;
                            self.finish_init(Err(e.to_string()));
                        }
                    }
                    return;
                }
                if let Some(result) = init.result() {
                    st.job = Job::None;
                    match result {
                        Ok(r) => {
                            st.jacobian = Some(r.j0);
                            st.displacement_noise_px2 = Some(r.displacement_noise_px2);
                            self.publish_jacobian(&r);
                            self.finish_init(Ok(r));
                        }
                        Err(e) => self.finish_init(Err(e.to_string())),
                    }
                }
            }
            Job::Servo {
                servo,
                applied,
                since,
                rows,
                epoch,
            } => {
                let Some(obs) = self.fresh(*since) else {
                    return;
                };
                if applied.norm() > 0.0
                    && let Some(why) = st.feed.after_move(obs.fingerprint)
                {
                    self.latch.trip(&why);
                    let text = format!("servo failed: {why}");
                    self.end_servo(&mut st.job, RuntimeEvent::ServoFailed(why), &text);
                    return;
                }
                let motors = self.motor_state.borrow().clone();
                let Some(pos) = motors.position_rad else {
                    return;
                };
                let out = servo.step(obs.marker, applied, &pos, &mut st.rng);
                if let Some(reason) = out.remeasure_started {
                    // The jogs that follow are not steps towards the target.
                    self.log.event("SERVO", reason.text());
                    self.events.send(RuntimeEvent::Log(reason.text().into()));
                }
                if let Some((joint, factor)) = out.jog_repeated {
                    let text = jog_repeated_text(joint, factor);
                    self.log.event("SERVO", &text);
                    self.events.send(RuntimeEvent::Log(text));
                }
                *applied = JointVector::zeros();
                *since = Instant::now();
                let mut dq_sent = JointVector::zeros();
                let mut move_error = None;
                if out.status == StepStatus::Moving && out.dq.norm() > 0.0 {
                    match self.move_and_wait(&out.dq, *epoch) {
                        Ok((a, _)) => {
                            *applied = a;
                            dq_sent = a;
                            *since = Instant::now();
                        }
                        Err(e) => move_error = Some(e.to_string()),
                    }
                }
                let q_after = self.motor_state.borrow().q.or(motors.q).unwrap_or_default();
                let mut rec = out.to_record(servo.steps(), self.log.t_s(), &q_after);
                rec.dq1 = dq_sent[0];
                rec.dq2 = dq_sent[1];
                rec.dq3 = dq_sent[2];
                rec.detect_ms = obs.detect_ms;
                self.log.step("SERVO", servo.law().key(), &rec);
                rows.push(rec.clone());
                st.jacobian = Some(out.jacobian);
                st.step_times.push(Instant::now());
                if st.step_times.len() > 20 {
                    st.step_times.remove(0);
                }
                let hz = rate(&st.step_times);
                self.error_ring.push(out.error_px);
                self.cond_ring.push(out.cond);
                let quality = servo::metrics::trajectory_quality(rows);
                self.telemetry.send_modify(|t| {
                    t.step = rec.step;
                    t.reference = Some(out.reference);
                    t.target = Some(out.target);
                    t.error_px = out.error_px;
                    // The ellipse shows the J whose cond is shown: scaled units.
                    t.jacobian = Some(servo::jacobian::to_row_major(&out.jacobian_scaled));
                    t.cond = out.cond;
                    t.kappa = out.kappa;
                    t.pso_iterations = out.pso_iterations;
                    t.last_dq = dq_sent;
                    t.quality = quality.is_finite().then_some(quality);
                    t.steps_per_s = hz;
                });
                let finished = match (out.status, move_error) {
                    (_, Some(e)) => Some(RuntimeEvent::ServoFailed(e)),
                    (StepStatus::Reached, _) => Some(RuntimeEvent::ServoReached),
                    (StepStatus::Failed(r), _) => {
                        // Safety failures latch the STOP (invariant 2); running
                        // out of steps is just a failed run.
                        let why = match r {
                            FailReason::MarkerLost => Some(format!(
                                "marker lost for {} frames",
                                self.config.safety.marker_lost_frames
                            )),
                            FailReason::CondHardLimit => Some(format!(
                                "cond(J) = {:.0} above the hard limit {:.0}",
                                out.cond, self.config.safety.cond_hard_limit
                            )),
                            FailReason::JointLimit => {
                                Some("joint limit: no motion left towards the target".into())
                            }
                            FailReason::StepCap | FailReason::InitRefused => None,
                        };
                        if let Some(why) = why {
                            self.latch.trip(&why);
                        }
                        Some(RuntimeEvent::ServoFailed(r.key().replace('_', " ")))
                    }
                    _ => None,
                };
                if let Some(ev) = finished {
                    let text = match &ev {
                        RuntimeEvent::ServoReached => {
                            format!("target reached in {} steps", rec.step)
                        }
                        RuntimeEvent::ServoFailed(e) => format!("servo failed: {e}"),
                        _ => String::new(),
                    };
                    self.end_servo(&mut st.job, ev, &text);
                }
            }
        }
    }

    /// Ends the servo run with `ev`, reached or failed: the run log's DONE
    /// or FAILED row saying `text`, IDLE, and the console told.
    fn end_servo(&self, job: &mut Job, ev: RuntimeEvent, text: &str) {
        let mode = if ev == RuntimeEvent::ServoReached {
            "DONE"
        } else {
            "FAILED"
        };
        self.log.event(mode, text);
        *job = Job::None;
        self.set_activity(Activity::Idle);
        self.events.send(ev);
    }

    fn publish_jacobian(&self, r: &InitResult) {
        // px per motor radian -> px per scaled unit, as the laws and the cond see it.
        let scaled = r.j0 * nalgebra::Matrix3::from_diagonal(&self.config.servo.joint_scale());
        self.telemetry.send_modify(|t| {
            t.jacobian = Some(servo::jacobian::to_row_major(&scaled));
            t.cond = r.cond;
        });
    }

    fn finish_init(&self, result: Result<InitResult, String>) {
        self.set_activity(Activity::Idle);
        match result {
            Ok(r) => {
                self.log
                    .event("IDLE", &format!("init ok: cond(J0) = {:.2}", r.cond));
                self.events.send(RuntimeEvent::InitDone(Ok(())));
            }
            Err(e) => {
                self.log.event("FAILED", &format!("init failed: {e}"));
                self.events.send(RuntimeEvent::InitDone(Err(e)));
            }
        }
    }

    /// Sends one move to the motor task and waits for its reply.
    fn move_and_wait(&self, dq: &JointVector, epoch: StopEpoch) -> MoveResult {
        let (tx, rx) = sync_channel(1);
        self.motor_tx
            .try_send(MoveCmd {
                dq: *dq,
                epoch,
                reply: tx,
            })
            .map_err(|_| MoveError::QueueFull)?;
        // The motor task answers within its move timeout; saturating, so no
        // setting can panic the control thread.
        let wait = Duration::from_millis(self.config.safety.link_timeout_ms.saturating_mul(4))
            .saturating_add(super::motors::move_timeout(
                self.config.motors.step_duration_s,
            ));
        rx.recv_timeout(wait).map_err(|_| MoveError::NoAnswer)?
    }
}

struct ControlState {
    job: Job,
    jacobian: Option<Jacobian>,
    /// The last initialisation's estimate of the displacement noise, px^2.
    displacement_noise_px2: Option<f64>,
    law: LawName,
    target: Pixel,
    rng: ChaCha8Rng,
    step_times: Vec<Instant>,
    /// Whether the camera still shows what the servo's moves do. (The
    /// initialisation needs no such check: a joint whose jog moves the
    /// marker less than the noise floor is refused at once.)
    feed: FrozenFeed,
}

/// A servo for `law` from `j` (px per motor radian), aimed at the
/// current target and told what the initialisation measured of the noise.
fn new_servo(
    config: &Config,
    law: LawName,
    j: Jacobian,
    target: Pixel,
    displacement_noise_px2: Option<f64>,
) -> Servo {
    let mut s = Servo::new(config, law, j);
    s.set_target(target);
    if let Some(r) = displacement_noise_px2 {
        s.assume_displacement_noise(r);
    }
    s
}

fn rate(times: &[Instant]) -> f64 {
    match (times.first(), times.last()) {
        (Some(a), Some(b)) if times.len() > 1 => {
            let dt = b.duration_since(*a).as_secs_f64();
            if dt > 0.0 {
                (times.len() - 1) as f64 / dt
            } else {
                0.0
            }
        }
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::{JogsInFlight, Latest, MAX_JOGS_IN_FLIGHT};

    #[test]
    fn jogs_in_flight_are_bounded_and_counted_back_out() {
        let jogs = JogsInFlight::default();
        for _ in 0..MAX_JOGS_IN_FLIGHT {
            assert!(jogs.try_enter());
        }
        assert!(!jogs.try_enter(), "one more than the bound");
        jogs.leave();
        assert!(jogs.try_enter(), "a finished jog makes room");
        for _ in 0..MAX_JOGS_IN_FLIGHT + 3 {
            jogs.leave(); // more leaves than entries never wrap around
        }
        assert!(jogs.try_enter());
    }

    #[test]
    fn latest_keeps_the_last_offer_and_asks_for_one_command() {
        let slot = Latest::default();
        assert!(slot.offer(1), "the first value needs a command");
        assert!(!slot.offer(2), "later ones ride on it");
        assert!(!slot.offer(3));
        assert_eq!(slot.take(), Some(3));
        assert_eq!(slot.take(), None);
        assert!(slot.offer(4), "taken: the next value needs a command again");
    }
}
