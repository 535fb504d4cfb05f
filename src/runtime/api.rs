//! The runtime's protocol: the commands it takes and the events it reports.
//!
//! The runtime owns these types and the tui depends on them, never the other
//! way round: the console's front end can change (or a second one be added)
//! without the runtime knowing.

use crate::config::LawName;
use crate::units::JointVector;

/// The reason the console starts with (invariant 1: it starts stopped).
pub const STARTUP_REASON: &str = "console started (safe start)";

/// What the runtime reports back to the app.
#[derive(Debug, Clone, PartialEq)]
pub enum RuntimeEvent {
    /// The STOP latch was set (watchdog, signal, motor fault, operator).
    Stopped(String),
    JogDone,
    InitDone(Result<(), String>),
    ServoReached,
    ServoFailed(String),
    Log(String),
}

/// What the app asks the runtime to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Trip the STOP latch with this reason.
    Stop(String),
    /// Clear the STOP latch (the operator confirmed); leaves the motors disarmed.
    ClearStop,
    Arm,
    Disarm,
    /// A relative jog, motor radians (clamped again in the motor task).
    Jog(JointVector),
    InitJacobian,
    ServoStart(LawName),
    ServoPause,
    SetLaw(LawName),
    SetTarget([f64; 2]),
    Record(bool),
    Quit,
}
