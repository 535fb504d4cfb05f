//! The edges of the world, each behind a small trait: motors and cameras.
//! Real drivers and the mock rig implement the same traits, so the runtime,
//! the studies and the tests run the same code on either.

pub mod camera;
pub mod hil;
pub mod mock;
pub mod motors;
#[cfg(unix)]
pub mod port_holders;

pub use camera::{Camera, CameraError, Frame, OpenCvCamera};
pub use hil::{HilCamera, PositionTap, RigKind, TappedMotors};
pub use mock::{FaultPlan, MockCamera, MockMotors, MockRig};
pub use motors::{
    AtJointLimit, Homing, LimitedMotors, MotorError, MotorState, MotorStatus, Motors,
    MotorsDecorator, Stopper, move_and_wait,
};

mod factory;
pub mod grbl;

pub use factory::{open_and_stop, open_motors};
pub use grbl::GrblMotors;
