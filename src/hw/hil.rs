//! Hardware in the loop: real motors, simulated tube and endoscope.
//!
//! Before a tube is mounted, a bench can run the whole loop (arm, init,
//! servo, reached) against its real controller: every position the driver
//! reports is tapped ([`TappedMotors`]) and the simulated CTR is put there
//! before each frame is rendered ([`HilCamera`]), so detection and the servo
//! laws see the controller's real timing (acceleration, planner, jog state,
//! completion polling). The plant is a stand-in for the tube only; it never
//! commands anything.

use std::sync::{Arc, Mutex};

use super::camera::{Camera, CameraError, Frame};
use super::mock::{MockCamera, MockRig};
use super::motors::{MotorError, MotorStatus, Motors, MotorsDecorator};
use crate::config::Config;
use crate::locks::lock;
use crate::sim::RenderStyle;
use crate::units::JointVector;

/// What the rig is made of, as the status bar and the run log say it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RigKind {
    /// Simulated motors and camera.
    Mock,
    /// Real motors and a real camera (what a snapshot without a rig shows).
    #[default]
    Real,
    /// Real motors, simulated tube and camera.
    HardwareInTheLoop,
}

impl RigKind {
    pub fn label(self) -> &'static str {
        match self {
            RigKind::Mock => "MOCK",
            RigKind::Real => "REAL",
            RigKind::HardwareInTheLoop => "REAL motors · SIM camera",
        }
    }
}

/// The last motor position a driver reported, shared with the camera.
#[derive(Clone, Default)]
pub struct PositionTap(Arc<Mutex<Option<JointVector>>>);

impl PositionTap {
    fn set(&self, p: Option<JointVector>) {
        *lock(&self.0) = p;
    }

    fn get(&self) -> Option<JointVector> {
        *lock(&self.0)
    }
}

/// A driver whose every reported position also goes to a [`PositionTap`].
pub struct TappedMotors<M: Motors> {
    inner: M,
    tap: PositionTap,
}

impl<M: Motors> TappedMotors<M> {
    pub fn new(inner: M, tap: PositionTap) -> Self {
        Self { inner, tap }
    }
}

impl<M: Motors> MotorsDecorator for TappedMotors<M> {
    fn inner(&self) -> &dyn Motors {
        &self.inner
    }
    fn inner_mut(&mut self) -> &mut dyn Motors {
        &mut self.inner
    }
    fn wrap_poll(&mut self) -> Result<MotorStatus, MotorError> {
        let status = self.inner.poll()?;
        self.tap.set(status.position_rad);
        Ok(status)
    }
}

/// The synthetic endoscope, looking from where the real motors put the
/// simulated tube.
pub struct HilCamera {
    rig: MockRig,
    tap: PositionTap,
    frames: MockCamera,
}

impl HilCamera {
    /// A camera over a fresh plant at the configured start. The controller's
    /// motor zero is taken as that start (`motors.joint_at_zero` = plant
    /// start, as for the mock driver), so the two agree from the first frame.
    pub fn new(config: &Config, tap: PositionTap) -> Result<Self, String> {
        let start = config.plant.start_joint();
        let zero = config.motors.joint_at_zero;
        let zero = [zero[0], zero[1], zero[2].to_radians()];
        if (0..3).any(|i| (start[i] - zero[i]).abs() > 1e-9) {
            return Err(
                "hardware-in-the-loop (camera.source = \"sim\" with a real driver) \
                        puts the simulated tube where the controller's motor zero is: \
                        motors.joint_at_zero must equal the plant start \
                        (plant.start_s1_mm, start_s2_mm, start_theta2_rad in degrees)"
                    .into(),
            );
        }
        let rig = MockRig::new(config);
        let frames = rig.camera(config, RenderStyle::default())?;
        Ok(Self { rig, tap, frames })
    }
}

impl Camera for HilCamera {
    fn grab(&mut self) -> Result<Option<Frame>, CameraError> {
        if let Some(reported) = self.tap.get() {
            let mut plant = self.rig.plant();
            let delta = reported - plant.motor_position();
            plant.actuate(&delta);
        }
        self.frames.grab()
    }

    fn describe(&self) -> String {
        "sim (hardware in the loop)".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_simulated_tube_follows_the_reported_motor_position() {
        let config = Config::default();
        let driver = MockRig::new(&config);
        let tap = PositionTap::default();
        let mut motors = TappedMotors::new(driver.motors(), tap.clone());
        let mut camera = HilCamera::new(&config, tap).expect("default config is consistent");
        let dq = JointVector::new(1.0, -0.5, 0.02);
        motors.start_move(&dq).expect("move");
        motors.poll().expect("poll");
        camera.grab().expect("frame");
        let seen = camera.rig.plant().motor_position();
        assert!((seen - driver.plant().motor_position()).norm() < 1e-12);
        assert!((seen - dq).norm() < 1e-12);
    }

    #[test]
    fn a_controller_zero_away_from_the_plant_start_is_refused() {
        let mut config = Config::default();
        config.motors.joint_at_zero[0] += 5.0;
        let err = HilCamera::new(&config, PositionTap::default()).err();
        assert!(err.is_some_and(|e| e.contains("motors.joint_at_zero")));
    }
}
