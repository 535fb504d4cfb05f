//! The one place that turns `[motors]` into a driver, always wrapped in the
//! [`LimitedMotors`] safety decorator so no caller can forget the limits.

use anyhow::Context;

use super::grbl::GrblMotors;
use super::mock::MockRig;
use super::motors::{LimitedMotors, Motors};
use crate::config::{Config, MotorDriver};

/// Opens the configured motors behind [`LimitedMotors`].
///
/// With `driver = "mock"` the motors act on `rig` (so the caller's mock
/// camera sees the same plant), or on a fresh rig when `rig` is `None`.
/// With `driver = "grbl"` `rig` is ignored and the port is opened and
/// handshaken; the error is one readable line.
pub fn open_motors(config: &Config, rig: Option<&MockRig>) -> anyhow::Result<Box<dyn Motors>> {
    let limits = config.motors.step_limits();
    Ok(match config.motors.driver {
        MotorDriver::Mock => {
            let motors = match rig {
                Some(r) => r.motors(),
                None => MockRig::new(config).motors(),
            };
            Box::new(LimitedMotors::new(motors, limits))
        }
        MotorDriver::Grbl => {
            let motors = GrblMotors::open(config)
                .with_context(|| format!("grbl on {}", config.motors.port))?;
            Box::new(LimitedMotors::new(motors, limits))
        }
    })
}
