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

#[cfg(test)]
mod tests {
    use std::time::Instant;

    use super::*;

    struct Rig {
        sup: Supervisor,
        obs: watch::Sender<Observation>,
        motors: watch::Sender<MotorTelemetry>,
        control: watch::Sender<ControlTelemetry>,
    }

    fn armed() -> Rig {
        let (latch, _rx) = StopLatch::new();
        latch.clear_confirmed();
        latch.arm().expect("arm");
        let heartbeat = Heartbeat::new();
        heartbeat.beat();
        let (obs, obs_rx) = watch::channel(Observation::default());
        let (motors, mot_rx) = watch::channel(MotorTelemetry {
            last_ok: Some(Instant::now()),
            ..MotorTelemetry::default()
        });
        let (control, ctl_rx) = watch::channel(ControlTelemetry::default());
        Rig {
            sup: Supervisor {
                safety: SafetyConfig {
                    heartbeat_timeout_ms: 60_000,
                    link_timeout_ms: 60_000,
                    ..SafetyConfig::default()
                },
                latch,
                heartbeat,
                observations: obs_rx,
                motors: mot_rx,
                control: ctl_rx,
            },
            obs,
            motors,
            control,
        }
    }

    #[test]
    fn quiet_when_all_is_well() {
        assert_eq!(armed().sup.check(), None);
    }

    #[test]
    fn invariant_2_marker_lost_for_n_frames_while_servoing() {
        let r = armed();
        r.control.send_modify(|c| c.activity = Activity::Servo);
        r.obs
            .send_modify(|o| o.lost_frames = r.sup.safety.marker_lost_frames - 1);
        assert_eq!(r.sup.check(), None, "one frame short");
        r.obs.send_modify(|o| o.lost_frames += 1);
        assert!(r.sup.check().is_some_and(|s| s.contains("marker lost")));
        // Idle with no marker is not a reason to stop.
        r.control.send_modify(|c| c.activity = Activity::Idle);
        assert_eq!(r.sup.check(), None);
    }

    #[test]
    fn invariant_2_cond_above_the_hard_limit_while_servoing() {
        let r = armed();
        r.control.send_modify(|c| {
            c.activity = Activity::Servo;
            c.cond = r.sup.safety.cond_hard_limit * 1.01;
        });
        assert!(r.sup.check().is_some_and(|s| s.contains("hard limit")));
    }

    #[test]
    fn invariant_2_motor_link_silent_while_armed() {
        let mut r = armed();
        r.sup.safety.link_timeout_ms = 10;
        r.motors.send_modify(|m| {
            m.last_ok = Instant::now().checked_sub(Duration::from_millis(50));
        });
        assert!(
            r.sup
                .check()
                .is_some_and(|s| s.contains("motor link silent"))
        );
        r.sup.latch.disarm();
        assert_eq!(
            r.sup.check(),
            None,
            "a silent link while disarmed is shown, not stopped"
        );
    }

    #[test]
    fn invariant_2_heartbeat_missing() {
        let mut r = armed();
        r.sup.safety.heartbeat_timeout_ms = 0;
        std::thread::sleep(Duration::from_millis(2));
        assert!(r.sup.check().is_some_and(|s| s.contains("heartbeat")));
    }
}
