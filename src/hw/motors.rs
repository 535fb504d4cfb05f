//! The motor interface every driver implements, and the safety decorator
//! that clamps every step before it leaves the process (invariant 3).

use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::units::{JointVector, LimitViolation, StepLimits};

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
    /// Refused by [`LimitedMotors`] with [`AtJointLimit::Refuse`].
    #[error("{0}")]
    JointLimit(LimitViolation),
}

/// What [`Motors::home`] did.
#[derive(Debug, Clone, PartialEq)]
pub enum Homing {
    /// The controller ran its homing cycle: the position is referenced again.
    Homed,
    /// The driver has no homing cycle (its zero is always known); says why.
    NotApplicable(String),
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
    /// Whether this driver moves real hardware. It decides the rig kind,
    /// and with it whether a simulated camera is hardware in the loop, so
    /// every driver must say it (no default).
    fn is_real(&self) -> bool;
    /// Waits, within the driver's own bound, until the controller confirms
    /// that motion ended after a [`Motors::stop`]; an error says why not.
    fn confirm_stopped(&mut self) -> Result<(), MotorError>;
    /// Runs the controller's homing cycle, waiting up to `timeout` for it.
    fn home(&mut self, timeout: Duration) -> Result<Homing, MotorError>;

    /// Clears a controller alarm (GRBL `$X`) and trusts the position again:
    /// an explicit operator action, never automatic.
    fn unlock(&mut self) -> Result<(), MotorError> {
        Ok(())
    }

    /// Reopens the link after a fault: an explicit operator action.
    fn reconnect(&mut self) -> Result<(), MotorError> {
        Ok(())
    }

    /// The smallest increment per motor (motor rad) a move can carry; a
    /// remainder under half of it cannot be sent, so a move that left only
    /// that is done. Zero for a driver that takes any increment as it is.
    fn resolution_rad(&self) -> JointVector {
        JointVector::zeros()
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

/// A driver that wraps another ([`LimitedMotors`], `TappedMotors`, a box):
/// it names its inner driver and overrides only the calls it changes; every
/// other [`Motors`] call goes straight through, so a new trait method is
/// forwarded in one place.
pub trait MotorsDecorator: Send {
    fn inner(&self) -> &dyn Motors;
    fn inner_mut(&mut self) -> &mut dyn Motors;

    /// The decorator's [`Motors::start_move`]; by default the inner one.
    fn wrap_start_move(&mut self, dq_rad: &JointVector) -> Result<JointVector, MotorError> {
        self.inner_mut().start_move(dq_rad)
    }
    /// The decorator's [`Motors::poll`]; by default the inner one.
    fn wrap_poll(&mut self) -> Result<MotorStatus, MotorError> {
        self.inner_mut().poll()
    }
}

impl<D: MotorsDecorator> Motors for D {
    fn start_move(&mut self, dq_rad: &JointVector) -> Result<JointVector, MotorError> {
        self.wrap_start_move(dq_rad)
    }
    fn poll(&mut self) -> Result<MotorStatus, MotorError> {
        self.wrap_poll()
    }
    fn stop(&mut self) -> Result<(), MotorError> {
        self.inner_mut().stop()
    }
    fn describe(&self) -> String {
        self.inner().describe()
    }
    fn is_real(&self) -> bool {
        self.inner().is_real()
    }
    fn confirm_stopped(&mut self) -> Result<(), MotorError> {
        self.inner_mut().confirm_stopped()
    }
    fn home(&mut self, timeout: Duration) -> Result<Homing, MotorError> {
        self.inner_mut().home(timeout)
    }
    fn unlock(&mut self) -> Result<(), MotorError> {
        self.inner_mut().unlock()
    }
    fn reconnect(&mut self) -> Result<(), MotorError> {
        self.inner_mut().reconnect()
    }
    fn resolution_rad(&self) -> JointVector {
        self.inner().resolution_rad()
    }
    fn raw_status(&self) -> Option<String> {
        self.inner().raw_status()
    }
    fn notes(&self) -> Vec<String> {
        self.inner().notes()
    }
    fn stopper(&self) -> Option<Stopper> {
        self.inner().stopper()
    }
}

impl MotorsDecorator for Box<dyn Motors> {
    fn inner(&self) -> &dyn Motors {
        &**self
    }
    fn inner_mut(&mut self) -> &mut dyn Motors {
        &mut **self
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

/// What [`LimitedMotors`] does with a step that would cross a joint limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AtJointLimit {
    /// Cut the step at the limit (drivers, studies, CLI jogs: the last guard).
    Clamp,
    /// Refuse the whole step with [`MotorError::JointLimit`], so the caller
    /// can trip the STOP (the console's motor task).
    Refuse,
}

/// Wraps any driver so that no step leaves the process beyond the limits:
/// every step is scaled to the per-motor maximum step, and a step that would
/// cross a joint limit is clamped or refused ([`AtJointLimit`]). A move is
/// refused while the position is unknown.
pub struct LimitedMotors<M: Motors> {
    inner: M,
    limits: StepLimits,
    at_limit: AtJointLimit,
}

impl<M: Motors> LimitedMotors<M> {
    pub fn new(inner: M, limits: StepLimits, at_limit: AtJointLimit) -> Self {
        Self {
            inner,
            limits,
            at_limit,
        }
    }

    pub fn limits(&self) -> &StepLimits {
        &self.limits
    }

    /// The wrapped driver itself (tests reach driver-specific calls).
    pub fn driver_mut(&mut self) -> &mut M {
        &mut self.inner
    }
}

impl<M: Motors> MotorsDecorator for LimitedMotors<M> {
    fn inner(&self) -> &dyn Motors {
        &self.inner
    }
    fn inner_mut(&mut self) -> &mut dyn Motors {
        &mut self.inner
    }

    fn wrap_start_move(&mut self, dq_rad: &JointVector) -> Result<JointVector, MotorError> {
        let at =
            self.inner.poll()?.position_rad.ok_or_else(|| {
                MotorError::PositionUnknown("re-zero or home before moving".into())
            })?;
        if self.at_limit == AtJointLimit::Refuse
            && let Some(v) = self.limits.violation(&at, dq_rad)
        {
            return Err(MotorError::JointLimit(v));
        }
        let clamped = self.limits.clamp(&at, dq_rad);
        if clamped.iter().all(|v| *v == 0.0) {
            return Ok(clamped);
        }
        self.inner.start_move(&clamped)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::hw::MockRig;

    /// A step that would take q2 (50 mm at the start) 10 mm past its upper
    /// limit, in motor radians.
    fn past_the_limit(config: &Config) -> JointVector {
        let room = config.motors.q_max[1] - config.plant.start_joint()[1];
        config
            .motors
            .joint_map()
            .motor_delta(&JointVector::new(0.0, room + 10.0, 0.0))
    }

    #[test]
    fn clamp_stops_the_step_at_the_limit_and_refuse_sends_nothing() {
        let mut config = Config::default();
        // One step may cover the whole way, so only the joint limit cuts it.
        config.motors.max_step_rad = [1e3; 3];
        let dq = past_the_limit(&config);

        let rig = MockRig::new(&config);
        let mut clamping = LimitedMotors::new(
            rig.motors(),
            config.motors.step_limits(),
            AtJointLimit::Clamp,
        );
        let sent = clamping.start_move(&dq).expect("clamped move");
        assert!(sent[1] > 0.0 && sent[1] < dq[1], "{sent:?} of {dq:?}");
        let at = clamping.poll().expect("poll").position_rad.expect("known");
        assert!(clamping.limits().within(&at), "{at:?}");

        let rig = MockRig::new(&config);
        let mut refusing = LimitedMotors::new(
            rig.motors(),
            config.motors.step_limits(),
            AtJointLimit::Refuse,
        );
        let err = refusing.start_move(&dq).expect_err("refused");
        assert!(
            matches!(&err, MotorError::JointLimit(v) if v.joint == 1),
            "{err:?}"
        );
        assert!(
            err.to_string()
                .starts_with("joint limit: q2 would reach 110.00 mm"),
            "{err}"
        );
        let at = refusing.poll().expect("poll").position_rad.expect("known");
        assert_eq!(at, JointVector::zeros(), "nothing may have moved");
    }

    #[test]
    fn decorators_forward_what_they_do_not_change() {
        let config = Config::default();
        let rig = MockRig::new(&config);
        let boxed: Box<dyn Motors> = Box::new(rig.motors());
        let mut limited =
            LimitedMotors::new(boxed, config.motors.step_limits(), AtJointLimit::Clamp);
        assert!(!limited.is_real());
        assert_eq!(limited.describe(), "mock");
        assert!(matches!(
            limited.home(Duration::from_secs(1)),
            Ok(Homing::NotApplicable(_))
        ));
        assert!(limited.confirm_stopped().is_ok());
        assert!(limited.stopper().is_some());
    }
}
