//! The one place that turns `[motors]` into a driver, always wrapped in the
//! [`LimitedMotors`] safety decorator so no caller can forget the limits.
//! A new driver is one arm in each function here, its folder and its config
//! section; everything else speaks [`Motors`].

use anyhow::Context;

use super::grbl::GrblMotors;
use super::mock::MockRig;
use super::motors::{AtJointLimit, LimitedMotors, Motors};
use crate::config::{Config, MotorDriver};

/// Opens the configured motors behind [`LimitedMotors`] (clamping).
///
/// With `driver = "mock"` the motors act on `rig` (so the caller's mock
/// camera sees the same plant), or on a fresh rig when `rig` is `None`.
/// With `driver = "grbl"` `rig` is ignored and the port is opened and
/// handshaken; the error is one readable line.
pub fn open_motors(config: &Config, rig: Option<&MockRig>) -> anyhow::Result<Box<dyn Motors>> {
    let driver: Box<dyn Motors> = match config.motors.driver {
        MotorDriver::Mock => Box::new(match rig {
            Some(r) => r.motors(),
            None => MockRig::new(config).motors(),
        }),
        MotorDriver::Grbl => Box::new(
            GrblMotors::open(config).with_context(|| format!("grbl on {}", config.motors.port))?,
        ),
    };
    Ok(limited(config, driver))
}

/// Opens the configured motors and stops them by the fastest route the
/// driver has (GRBL: the stop bytes go out before the handshake), for a STOP
/// from a separate process (`ctrvs hw stop`, `ctrvs-stop`). The caller then
/// waits with [`Motors::confirm_stopped`].
pub fn open_and_stop(config: &Config) -> anyhow::Result<Box<dyn Motors>> {
    let driver: Box<dyn Motors> = match config.motors.driver {
        MotorDriver::Mock => {
            let mut m = MockRig::new(config).motors();
            m.stop()?;
            Box::new(m)
        }
        MotorDriver::Grbl => Box::new(
            GrblMotors::open_and_stop(config)
                .with_context(|| format!("grbl on {}", config.motors.port))?
                .0,
        ),
    };
    Ok(limited(config, driver))
}

fn limited(config: &Config, driver: Box<dyn Motors>) -> Box<dyn Motors> {
    Box::new(LimitedMotors::new(
        driver,
        config.motors.step_limits(),
        AtJointLimit::Clamp,
    ))
}
