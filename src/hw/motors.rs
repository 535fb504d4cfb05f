//! The motor interface every driver implements, and the safety decorator
//! that clamps every step before it leaves the process (invariant 3).

use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::units::{JointVector, StepLimits};

/// What a motor controller is doing.
#[derive(Debug, Clone, PartialEq)]
pub enum MotorState {
    Idle,
    Moving,
    /// Feed hold: stopped, motion may resume.
    Hold,
    /// The controller refuses motion until unlocked or reset.
    Alarm(String),
}

/// A snapshot from [`Motors::poll`].
#[derive(Debug, Clone, PartialEq)]
pub struct MotorStatus {
    pub state: MotorState,
    /// Motor radians from zero; `None` when the position is unknown (e.g.
    /// after a reset in motion, until the operator re-zeros).
    pub position_rad: Option<JointVector>,
}

/// Why a motor call failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MotorError {
    #[error("motor link: {0}")]
    Link(String),
    #[error("motor controller alarm: {0}")]
    Alarm(String),
    #[error("motor command refused: {0}")]
    Refused(String),
    #[error("motor position unknown: {0}")]
    PositionUnknown(String),
}

/// Ends motion from any thread without `&mut` access to the driver, so a
/// STOP key never waits for the thread that owns the motors.
pub type Stopper = Arc<dyn Fn() -> Result<(), MotorError> + Send + Sync>;

/// A motor controller for the three joints, in motor radians.
///
/// `start_move` returns at once; `poll` reports progress; `stop` must work
/// at any time, including while a move is in progress.
pub trait Motors: Send {
    /// Starts a relative move; returns the increment actually commanded.
    fn start_move(&mut self, dq_rad: &JointVector) -> Result<JointVector, MotorError>;
    /// Current state and position.
    fn poll(&mut self) -> Result<MotorStatus, MotorError>;
    /// Ends any motion as fast as the hardware allows.
    fn stop(&mut self) -> Result<(), MotorError>;
    /// A short human name ("mock", "grbl /dev/ttyUSB0").
    fn describe(&self) -> String;

    /// Clears a controller alarm (GRBL `$X`) and trusts the position again:
    /// an explicit operator action, never automatic.
    fn unlock(&mut self) -> Result<(), MotorError> {
        Ok(())
    }

    /// Reopens the link after a fault: an explicit operator action.
    fn reconnect(&mut self) -> Result<(), MotorError> {
        Ok(())
    }

    /// The controller's last raw status line, when it has one.
    fn raw_status(&self) -> Option<String> {
        None
    }

    /// Connect-time notes for the operator (banner, settings mismatches).
    fn notes(&self) -> Vec<String> {
        Vec::new()
    }

    /// A thread-safe STOP for this driver, when it has one; otherwise call
    /// [`Motors::stop`] on the owning thread.
    fn stopper(&self) -> Option<Stopper> {
        None
    }
}

impl<M: Motors + ?Sized> Motors for Box<M> {
    fn start_move(&mut self, dq_rad: &JointVector) -> Result<JointVector, MotorError> {
        (**self).start_move(dq_rad)
    }
    fn poll(&mut self) -> Result<MotorStatus, MotorError> {
        (**self).poll()
    }
    fn stop(&mut self) -> Result<(), MotorError> {
        (**self).stop()
    }
    fn describe(&self) -> String {
        (**self).describe()
    }
    fn unlock(&mut self) -> Result<(), MotorError> {
        (**self).unlock()
    }
    fn reconnect(&mut self) -> Result<(), MotorError> {
        (**self).reconnect()
    }
    fn raw_status(&self) -> Option<String> {
        (**self).raw_status()
    }
    fn notes(&self) -> Vec<String> {
        (**self).notes()
    }
    fn stopper(&self) -> Option<Stopper> {
        (**self).stopper()
    }
}

/// Starts a move and polls until the controller is idle again.
pub fn move_and_wait(
    motors: &mut dyn Motors,
    dq_rad: &JointVector,
    poll_every: Duration,
    timeout: Duration,
) -> Result<(JointVector, MotorStatus), MotorError> {
    let commanded = motors.start_move(dq_rad)?;
    let deadline = Instant::now().checked_add(timeout);
    loop {
        let status = motors.poll()?;
        match &status.state {
            MotorState::Idle => return Ok((commanded, status)),
            MotorState::Alarm(a) => return Err(MotorError::Alarm(a.clone())),
            MotorState::Moving | MotorState::Hold => {}
        }
        if deadline.is_some_and(|d| Instant::now() >= d) {
            return Err(MotorError::Link(format!(
                "move did not finish within {} ms",
                timeout.as_millis()
            )));
        }
        std::thread::sleep(poll_every);
    }
}

/// Wraps any driver so that every step is clamped by [`StepLimits`] before
/// the driver sees it. A move is refused while the position is unknown.
pub struct LimitedMotors<M: Motors> {
    inner: M,
    limits: StepLimits,
    last_position: Option<JointVector>,
}

impl<M: Motors> LimitedMotors<M> {
    pub fn new(inner: M, limits: StepLimits) -> Self {
        Self {
            inner,
            limits,
            last_position: Some(JointVector::zeros()),
        }
    }

    pub fn limits(&self) -> &StepLimits {
        &self.limits
    }

    pub fn inner_mut(&mut self) -> &mut M {
        &mut self.inner
    }
}

impl<M: Motors> Motors for LimitedMotors<M> {
    fn start_move(&mut self, dq_rad: &JointVector) -> Result<JointVector, MotorError> {
        let status = self.inner.poll()?;
        self.last_position = status.position_rad;
        let at = self
            .last_position
            .ok_or_else(|| MotorError::PositionUnknown("re-zero or home before moving".into()))?;
        let clamped = self.limits.clamp(&at, dq_rad);
        if clamped.iter().all(|v| *v == 0.0) {
            return Ok(clamped);
        }
        self.inner.start_move(&clamped)
    }

    fn poll(&mut self) -> Result<MotorStatus, MotorError> {
        let status = self.inner.poll()?;
        self.last_position = status.position_rad;
        Ok(status)
    }

    fn stop(&mut self) -> Result<(), MotorError> {
        self.inner.stop()
    }

    fn describe(&self) -> String {
        self.inner.describe()
    }

    fn unlock(&mut self) -> Result<(), MotorError> {
        self.inner.unlock()
    }

    fn reconnect(&mut self) -> Result<(), MotorError> {
        self.inner.reconnect()
    }

    fn raw_status(&self) -> Option<String> {
        self.inner.raw_status()
    }

    fn notes(&self) -> Vec<String> {
        self.inner.notes()
    }

    fn stopper(&self) -> Option<Stopper> {
        self.inner.stopper()
    }
}
