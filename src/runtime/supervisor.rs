//! The supervisor: watchdogs that trip the STOP latch with their reason.
//! UI heartbeat missing, marker lost for N frames while moving under
//! vision, motor link silent, cond above the hard limit. (A motor error and
//! a step that would cross a joint limit are tripped by the motor task
//! itself, where they are seen first.)

use std::time::Duration;

use tokio::sync::watch;

use crate::config::SafetyConfig;

use super::safety::{Heartbeat, StopLatch};
use super::telemetry::{Activity, ControlTelemetry, MotorTelemetry, Observation};

/// How often the watchdogs look.
pub const PERIOD: Duration = Duration::from_millis(20);

/// Inputs of the watchdogs.
pub struct Supervisor {
    pub safety: SafetyConfig,
    pub latch: StopLatch,
    pub heartbeat: Heartbeat,
    pub observations: watch::Receiver<Observation>,
    pub motors: watch::Receiver<MotorTelemetry>,
    pub control: watch::Receiver<ControlTelemetry>,
}

impl Supervisor {
    /// One look: the reason to stop, if any. Pure over its inputs, so the
    /// watchdogs can be tested without clocks.
    pub fn check(&self) -> Option<String> {
        if self.latch.is_stopped() {
            return None;
        }
        let hb = self.heartbeat.age_ms();
        if hb > self.safety.heartbeat_timeout_ms {
            return Some(format!("UI heartbeat lost ({hb} ms)"));
        }
        let activity = self.control.borrow().activity;
        let moving_by_vision = matches!(activity, Activity::Servo | Activity::Init);
        let lost = self.observations.borrow().lost_frames;
        if moving_by_vision && lost >= self.safety.marker_lost_frames {
            return Some(format!("marker lost for {lost} frames"));
        }
        if self.latch.is_armed() {
            let m = self.motors.borrow();
            if let Some(age) = m.last_ok.map(|t| t.elapsed().as_millis())
                && age > u128::from(self.safety.link_timeout_ms)
            {
                return Some(format!("motor link silent for {age} ms"));
            }
        }
        let cond = self.control.borrow().cond;
        if activity == Activity::Servo && cond.is_finite() && cond > self.safety.cond_hard_limit {
            return Some(format!(
                "cond(J) = {cond:.0} above the hard limit {:.0}",
                self.safety.cond_hard_limit
            ));
        }
        None
    }

    /// Runs until the latch's owner drops the runtime.
    pub async fn run(self, quit: std::sync::Arc<std::sync::atomic::AtomicBool>) {
        let mut tick = tokio::time::interval(PERIOD);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        while !quit.load(std::sync::atomic::Ordering::Relaxed) {
            tick.tick().await;
            if let Some(reason) = self.check() {
                tracing::warn!("supervisor STOP: {reason}");
                self.latch.trip(&reason);
            }
        }
    }
}
