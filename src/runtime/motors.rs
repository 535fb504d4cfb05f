//! The motor task: the only owner of the `Motors` driver, on its own thread
//! because driver calls block (serial I/O, the mock's injected link delay).
//!
//! Each turn of its loop reads the stop channel before the command queue,
//! and checks the latch again right before a move leaves, so a STOP pre-empts
//! every queued move. Moves are refused unless armed and not stopped
//! (invariant 1); the `LimitedMotors` decorator (refusing) turns a move that
//! would cross a joint limit into an error, which trips the STOP
//! (invariant 3), and the driver's own decorator (clamping) is the last guard.
//!
//! A move is answered only when the controller reports it finished: a real
//! controller accelerates, plans and jogs for a while after it accepted the
//! command, and the servo loop must see the camera after the motion, not
//! during it. A STOP ends the wait at once.

use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tokio::sync::watch;

use crate::hw::{LimitedMotors, MotorError, MotorState, MotorStatus, Motors};
use crate::units::JointVector;

use super::safety::{StopEpoch, StopLatch, StopRequest};
use super::telemetry::MotorTelemetry;
use super::workers::Workers;
use super::{EventSink, SharedLog};

/// How long the loop waits for a command before it looks at the stop channel again.
const TURN: Duration = Duration::from_millis(1);
/// How often the link is polled when nothing happens.
const POLL_EVERY: Duration = Duration::from_millis(50);
/// How often a moving controller is polled for the end of the move.
const POLL_MOVING: Duration = Duration::from_millis(5);
/// Longest a move may take beyond its planned duration (acceleration on a
/// slow axis, a busy planner) before it counts as stuck.
const MOVE_SLACK: Duration = Duration::from_secs(10);

/// How long a move of planned duration `step_duration_s` may take in all.
pub fn move_timeout(step_duration_s: f64) -> Duration {
    Duration::try_from_secs_f64(step_duration_s * 4.0)
        .unwrap_or(Duration::MAX)
        .saturating_add(MOVE_SLACK)
}

/// Why a move was not made or did not finish.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MoveError {
    #[error("move refused: not armed, or a STOP since it was asked for")]
    NotPermitted,
    #[error("move refused: a STOP since it was asked for")]
    StopLatched,
    #[error("move refused: motor position unknown")]
    PositionUnknown,
    #[error("move ended by STOP")]
    EndedByStop,
    /// Ended by a disarm, or by a STOP already cleared again.
    #[error("move ended by a disarm or STOP since it was asked for")]
    EndedSinceAsked,
    #[error("motor controller alarm during a move: {0}")]
    AlarmDuringMove(String),
    #[error("move did not finish within {0:.1} s")]
    Timeout(f64),
    #[error("motor queue full: move refused")]
    QueueFull,
    #[error("motor task did not answer")]
    NoAnswer,
    /// The driver's own error, joint limits included ("joint limit: ...").
    #[error("{0}")]
    Motor(#[from] MotorError),
}

/// The result of a move: the increment actually commanded and the motor position after it.
pub type MoveResult = Result<(JointVector, JointVector), MoveError>;

/// A command for the motor task.
#[derive(Debug)]
pub struct MoveCmd {
    pub dq: JointVector,
    /// When the operator asked for it: a STOP since refuses it.
    pub epoch: StopEpoch,
    pub reply: SyncSender<MoveResult>,
}

pub struct MotorTask {
    pub motors: LimitedMotors<Box<dyn Motors>>,
    /// How long a move may take before it counts as stuck ([`move_timeout`]).
    pub move_timeout: Duration,
    pub latch: StopLatch,
    pub stop_rx: Receiver<StopRequest>,
    pub cmd_rx: Receiver<MoveCmd>,
    pub telemetry: watch::Sender<MotorTelemetry>,
    pub events: EventSink,
    pub log: SharedLog,
}

impl MotorTask {
    pub fn spawn(self, workers: &Workers) -> std::io::Result<JoinHandle<()>> {
        workers.spawn("motors", self, Self::run)
    }

    /// Runs until the control task hangs up (at quit); stops the motors on the way out.
    fn run(&mut self) -> Result<(), String> {
        let mut last_poll = Instant::now() - POLL_EVERY;
        self.poll();
        loop {
            // 1. The stop channel, before anything else.
            if !self.drain_stops() {
                return Ok(());
            }
            // 2. One command, if any.
            match self.cmd_rx.recv_timeout(TURN) {
                Ok(cmd) => {
                    let result = self.do_move(&cmd.dq, cmd.epoch);
                    let _ = cmd.reply.try_send(result);
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => {
                    // Shutting down: record any stop still queued, then stop.
                    self.drain_stops();
                    let _ = self.motors.stop();
                    return Ok(());
                }
            }
            if last_poll.elapsed() >= POLL_EVERY {
                last_poll = Instant::now();
                self.poll();
            }
        }
    }

    /// Handles every queued stop request: one stop command to the motors,
    /// one log row per reason. False when the runtime is gone.
    fn drain_stops(&mut self) -> bool {
        let mut requests = Vec::new();
        let mut alive = true;
        loop {
            match self.stop_rx.try_recv() {
                Ok(r) => requests.push(r),
                Err(std::sync::mpsc::TryRecvError::Empty) => break,
                Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                    alive = false;
                    break;
                }
            }
        }
        if !requests.is_empty() {
            self.stop(&requests);
        }
        if !alive {
            let _ = self.motors.stop();
        }
        alive
    }

    fn stop(&mut self, requests: &[StopRequest]) {
        let result = self.motors.stop();
        self.telemetry.send_modify(|t| {
            t.stops += 1;
            if let Err(e) = &result {
                t.last_error = Some(e.to_string());
            } else {
                t.last_ok = Some(Instant::now());
            }
        });
        for r in requests {
            if r.latched {
                self.log.event("STOPPED", &format!("STOP: {}", r.reason));
            } else {
                self.log
                    .event("DISARMED", &format!("motors stopped: {}", r.reason));
            }
        }
        if let Err(e) = result {
            if !self.latch.is_stopped() {
                // A disarm whose stop failed: the motors may still move.
                self.latch
                    .trip(&format!("motor stop on disarm failed: {e}"));
            }
            self.events
                .log(format!("motor stop reported an error: {e} (latch holds)"));
        }
    }

    /// Publishes a status the driver reported.
    fn publish(&self, status: &MotorStatus) {
        let map = &self.motors.limits().map;
        self.telemetry.send_modify(|t| {
            t.describe = self.motors.describe();
            t.position_rad = status.position_rad;
            t.q = status.position_rad.map(|p| map.joint_from_motor(&p));
            t.last_ok = Some(Instant::now());
            t.last_error = None;
        });
    }

    fn poll(&mut self) {
        match self.motors.poll() {
            Ok(status) => self.publish(&status),
            Err(e) => {
                let msg = e.to_string();
                let first = self.telemetry.borrow().last_error.is_none();
                self.telemetry
                    .send_modify(|t| t.last_error = Some(msg.clone()));
                if first && self.latch.is_armed() {
                    // The error names its kind ("motor link: ...").
                    self.latch.trip(&msg);
                }
            }
        }
    }

    fn do_move(&mut self, dq: &JointVector, epoch: StopEpoch) -> MoveResult {
        if !self.latch.may_move_for(epoch) {
            return Err(MoveError::NotPermitted);
        }
        let at = self
            .poll_or_trip()?
            .position_rad
            .ok_or(MoveError::PositionUnknown)?;
        // Last look at the latch, atomic with the move leaving the process.
        // The decorator refuses a step that would cross a joint limit.
        let sent = self
            .latch
            .with_motion_permit(epoch, || self.motors.start_move(dq))
            .ok_or(MoveError::StopLatched)?;
        let applied = sent.map_err(|e| self.trip(e.into()))?;
        if self.latch.epoch() != epoch {
            // A STOP came while the move was stuck leaving (the direct stop
            // did not wait for it), even if it was cleared since: end the
            // move now.
            let _ = self.motors.stop();
        }
        self.telemetry.send_modify(|t| t.moves += 1);
        self.wait_until_done(epoch)?;
        let pos = self.telemetry.borrow().position_rad.unwrap_or(at + applied);
        Ok((applied, pos))
    }

    /// Trips the STOP with the error as the reason, and hands it back.
    fn trip(&self, e: MoveError) -> MoveError {
        self.latch.trip(&e.to_string());
        e
    }

    /// Polls the driver; a failure trips the STOP.
    fn poll_or_trip(&mut self) -> Result<MotorStatus, MoveError> {
        self.motors.poll().map_err(|e| self.trip(e.into()))
    }

    /// Polls until the controller reports the move finished. A STOP since
    /// `epoch` ends the wait, cleared or not (the stop itself is handled on
    /// the next turn of the loop); an alarm, a link fault or a move that
    /// takes too long trips the STOP.
    fn wait_until_done(&mut self, epoch: StopEpoch) -> Result<(), MoveError> {
        // No deadline at all if the timeout reaches past the clock's range.
        let deadline = Instant::now().checked_add(self.move_timeout);
        loop {
            if self.latch.is_stopped() {
                return Err(MoveError::EndedByStop);
            }
            if self.latch.epoch() != epoch {
                return Err(MoveError::EndedSinceAsked);
            }
            let status = self.poll_or_trip()?;
            self.publish(&status);
            match status.state {
                MotorState::Idle => return Ok(()),
                MotorState::Alarm(a) => return Err(self.trip(MoveError::AlarmDuringMove(a))),
                MotorState::Moving | MotorState::Hold => {}
            }
            if deadline.is_some_and(|d| Instant::now() >= d) {
                return Err(self.trip(MoveError::Timeout(self.move_timeout.as_secs_f64())));
            }
            std::thread::sleep(POLL_MOVING);
        }
    }
}
