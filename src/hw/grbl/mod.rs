//! GRBL 1.1 motor driver: the [`Motors`] trait over a serial link.
//!
//! Axes: X = q1 (mm), Y = q2 (mm), Z = q3 (radians of inner-tube rotation).
//! Moves are relative `$J=` jogs, so a jog cancel (0x85) ends them at once
//! without a reset; completion and position come from `?` status reports.
//! Joint limits are enforced by [`super::LimitedMotors`] before anything
//! reaches this driver: the CTR's coupled limits cannot be GRBL soft limits.

pub mod link;
pub mod protocol;
mod settings;

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serialport::SerialPort;

use self::link::{Link, LinkError, LinkOptions, StopHandle, StopKind};
use self::protocol::{GrblState, JOG_RESOLUTION, StatusReport, jog_axes, jog_line, realtime};
use super::motors::{Homing, MotorError, MotorState, MotorStatus, Motors, Stopper};
use crate::config::{Config, GrblConfig};
use crate::locks::lock;
use crate::units::{JointMap, JointVector};

pub use settings::check_settings;

/// The GRBL driver. Create with [`GrblMotors::open`] (a port path) or
/// [`GrblMotors::from_port`] (an already open port, e.g. a pty in tests).
pub struct GrblMotors {
    link: Link,
    /// Set when opened by path, so that [`Motors::reconnect`] can reopen it.
    path: Option<(String, u32)>,
    grbl: GrblConfig,
    map: JointMap,
    step_duration_s: f64,
    silence: Duration,
    /// Effective feed caps: the lower of config and `$110..$112`.
    max_rate: [f64; 3],
    /// Connect-time notes: settings mismatches, build info.
    notes: Vec<String>,
    /// Statuses older than this do not describe the last command.
    fresh_after: Instant,
    /// The current link's STOP handle, swapped on reconnect so that a
    /// [`Stopper`] handed out earlier keeps working.
    stop_slot: Arc<Mutex<StopHandle>>,
}

impl GrblMotors {
    /// Opens `config.motors.port`, waits for the banner, reads `$I` and `$$`.
    pub fn open(config: &Config) -> Result<Self, MotorError> {
        let m = &config.motors;
        let port = open_port(&m.port, m.baud, &m.grbl)?;
        let mut me = Self::from_port(port, &m.port, config)?;
        me.path = Some((m.port.clone(), m.baud));
        Ok(me)
    }

    /// Like [`GrblMotors::open`], but writes jog cancel and feed hold the
    /// moment the port is open (before the handshake), confirms that motion
    /// ended (resetting out of `Hold:0`, which keeps the position), and only
    /// then runs the handshake (GRBL refuses `$$` while in a hold): the
    /// fastest STOP a separate process (`ctrvs hw stop`) can give.
    pub fn open_and_stop(config: &Config) -> Result<(Self, Instant), MotorError> {
        let m = &config.motors;
        let mut port = open_port(&m.port, m.baud, &m.grbl)?;
        port.write_all(&[realtime::JOG_CANCEL, realtime::FEED_HOLD])
            .and_then(|()| port.flush())
            .map_err(|e| MotorError::Link(format!("write to {} failed: {e}", m.port)))?;
        let sent = Instant::now();
        let mut me = Self::start(port, &m.port, config)?;
        me.path = Some((m.port.clone(), m.baud));
        me.link.stop(StopKind::FeedHoldThenReset)?;
        // Polling is not on yet: ask for the reports the confirmation needs.
        let g = &config.motors.grbl;
        let bound = Duration::from_millis(
            g.banner_timeout_ms
                .saturating_add(g.stop_confirm_ms.saturating_mul(2)),
        );
        let deadline = link::deadline_after(bound);
        while Instant::now() < deadline {
            let s = me.link.state();
            if s.stop_confirmed_at.is_some() || s.fault.is_some() {
                break;
            }
            drop(s);
            me.link.send_realtime(&[realtime::STATUS])?;
            me.link.wait_until(Duration::from_millis(50), |s| {
                s.stop_confirmed_at.is_some() || s.fault.is_some()
            });
        }
        me.handshake()?;
        Ok((me, sent))
    }

    /// Runs the handshake on an open port.
    pub fn from_port(
        port: Box<dyn SerialPort>,
        name: &str,
        config: &Config,
    ) -> Result<Self, MotorError> {
        let mut me = Self::start(port, name, config)?;
        me.handshake()?;
        Ok(me)
    }

    /// Starts the link thread on an open port, without any handshake.
    fn start(port: Box<dyn SerialPort>, name: &str, config: &Config) -> Result<Self, MotorError> {
        let m = &config.motors;
        let g = &m.grbl;
        let silence = Duration::from_millis(config.safety.link_timeout_ms);
        let options = LinkOptions {
            poll_period: poll_period(g)?,
            silence_timeout: silence,
            max_garbage_lines: g.max_garbage_lines,
            stop_confirm: Duration::from_millis(g.stop_confirm_ms),
        };
        let link = Link::start(
            port,
            name,
            options,
            Duration::from_millis(g.write_timeout_ms),
        )?;
        let stop_slot = Arc::new(Mutex::new(link.stop_handle()));
        Ok(Self {
            link,
            path: None,
            grbl: g.clone(),
            map: m.joint_map(),
            step_duration_s: m.step_duration_s,
            silence,
            max_rate: g.max_rate_per_min,
            notes: Vec::new(),
            fresh_after: Instant::now(),
            stop_slot,
        })
    }

    fn reply_timeout(&self) -> Duration {
        Duration::from_millis(self.grbl.reply_timeout_ms)
    }

    fn handshake(&mut self) -> Result<(), MotorError> {
        let name = self.link.port_name().to_string();
        let banner_timeout = Duration::from_millis(self.grbl.banner_timeout_ms);
        let got_banner = self.link.wait_until(banner_timeout, |s| s.banner.is_some());
        if !got_banner {
            // Boards that do not reset on DTR (grblHAL, native USB) stay
            // quiet; a status answer proves the controller is there.
            self.link.send_realtime(&[realtime::STATUS])?;
            let answered = self
                .link
                .wait_until(self.reply_timeout(), |s| s.status.is_some());
            if !answered {
                let fault = self.link.state().fault.clone();
                return Err(MotorError::Link(fault.unwrap_or_else(|| {
                    format!(
                        "no GRBL banner or status from {name} within {} ms (check the port, baud rate 115200 and power)",
                        banner_timeout.as_millis() + self.reply_timeout().as_millis()
                    )
                })));
            }
            self.notes
                .push("no banner at connect (controller did not reset); it answered `?`".into());
        }
        if let Some(b) = self.link.state().banner.clone() {
            if !b.contains(" 1.1") {
                return Err(MotorError::Refused(format!(
                    "{name} answered `{b}`, which is not GRBL 1.1"
                )));
            }
            self.notes.push(b);
        }
        // Give a post-reset `[MSG:'$H'|'$X' to unlock]` / ALARM line a moment.
        let timeout = self.reply_timeout();
        match self.link.command("$I", timeout) {
            Ok(info) => self.notes.extend(info),
            Err(e @ LinkError::Fault(_)) => return Err(e.into()),
            Err(e) => self.notes.push(format!("$I: {e}")),
        }
        match self.link.command("$$", timeout) {
            Ok(_) => {}
            Err(e @ LinkError::Fault(_)) => return Err(e.into()),
            Err(e) => self.notes.push(format!("$$: {e}")),
        }
        let settings = self.link.state().settings.clone();
        if got_banner && settings.get(&22).is_some_and(|v| *v == 0.0) {
            // An Uno resets when the port opens; without homing its MPos
            // restarts at 0 wherever the robot stands.
            self.notes.push(
                "controller restarted on connect and homing is off ($22=0): MPos 0 = the current pose, taken as motors.joint_at_zero".into(),
            );
        }
        let check = check_settings(&settings, &self.grbl)?;
        self.max_rate = check.max_rate;
        self.notes.extend(check.warnings.iter().cloned());
        for w in &check.warnings {
            tracing::warn!("grbl {name}: {w}");
        }
        self.link.start_watching();
        self.fresh_after = Instant::now();
        let status = self.poll()?;
        if let MotorState::Alarm(a) = &status.state {
            let mut s = self.link.state();
            if s.position_lost.is_none() {
                s.position_lost = Some(format!(
                    "controller was in alarm at connect ({a}); home or unlock"
                ));
            }
        }
        Ok(())
    }

    /// Connect-time notes: banner, build info, settings mismatches.
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    /// When the last STOP-class real-time byte left (for latency figures).
    pub fn last_stop_byte_at(&self) -> Option<Instant> {
        self.link.last_realtime_at()
    }

    /// When motion was last confirmed ended after a STOP.
    pub fn stop_confirmed_at(&self) -> Option<Instant> {
        self.link.state().stop_confirmed_at
    }

    /// Waits until the last STOP is confirmed (or the link faults).
    pub fn wait_stop_confirmed(&self, timeout: Duration) -> Result<(), MotorError> {
        let ok = self.link.wait_until(timeout, |s| {
            s.stop_confirmed_at.is_some() || s.fault.is_some()
        });
        let s = self.link.state();
        if let Some(f) = &s.fault {
            return Err(MotorError::Link(f.clone()));
        }
        if ok {
            Ok(())
        } else {
            Err(MotorError::Link(format!(
                "motion not confirmed ended within {} ms of STOP",
                timeout.as_millis()
            )))
        }
    }

    /// Runs the homing cycle (`$H`, needs `$22=1`) and waits up to `timeout`
    /// for its `ok`, which GRBL sends only when the cycle ends. Homing
    /// re-references the machine position, so it clears "position unknown".
    fn run_homing_cycle(&mut self, timeout: Duration) -> Result<(), MotorError> {
        // The cycle answers no `?` until it ends (`LinkState::homing`): the
        // silence watchdog took a homing robot for a dead link (on grbl-sim
        // after 500 ms); the cycle's own `timeout` bounds the wait instead.
        // A failed cycle (switch not found, pull-off failed) answers
        // `ALARM:N`, then `ok`: only an alarm-free cycle has homed.
        {
            let mut s = self.link.state();
            s.alarm = None;
            s.homing = true;
        }
        let homed = self.link.command("$H", timeout);
        self.link.state().homing = false;
        self.link.start_watching();
        homed?;
        let mut s = self.link.state();
        if let Some(alarm) = s.alarm.clone() {
            return Err(MotorError::Alarm(format!(
                "homing failed: {alarm}; the position stays unknown"
            )));
        }
        s.position_lost = None;
        drop(s);
        self.fresh_after = Instant::now();
        Ok(())
    }

    /// Age of the latest status report (for freshness figures).
    pub fn status_age(&self) -> Option<Duration> {
        self.link.state().status.as_ref().map(|s| s.at.elapsed())
    }

    /// Bytes we believe sit unacknowledged in GRBL's RX buffer.
    pub fn in_flight_bytes(&self) -> usize {
        self.link.state().in_flight_bytes()
    }

    /// Feed (units/min) for a jog of `d` GRBL units: the configured step
    /// duration, capped so that no axis exceeds its max rate.
    fn feed_for(&self, d: [f64; 3]) -> f64 {
        let len = d.iter().map(|v| v * v).sum::<f64>().sqrt();
        let mut feed = len / self.step_duration_s * 60.0;
        for (di, rate) in d.iter().zip(self.max_rate) {
            if di.abs() > 0.0 {
                feed = feed.min(rate * len / di.abs());
            }
        }
        feed
    }

    /// Waits for a status report newer than `fresh_after`, asking for one.
    fn fresh_status(&mut self) -> Result<StatusReport, MotorError> {
        let after = self.fresh_after;
        let fresh = |s: &link::LinkState| {
            s.fault.is_some() || s.status.as_ref().is_some_and(|st| st.at > after)
        };
        if !fresh(&self.link.state()) {
            self.link.send_realtime(&[realtime::STATUS])?;
            self.link.wait_until(self.silence, fresh);
        }
        let mut s = self.link.state();
        if let Some(f) = &s.fault {
            return Err(MotorError::Link(f.clone()));
        }
        match &s.status {
            Some(st) if st.at > after => Ok(st.report.clone()),
            _ => {
                // Latched like any other silence: the runtime must not see
                // the link come and go.
                let reason = format!(
                    "no status report from {} within {} ms",
                    self.link.port_name(),
                    self.silence.as_millis()
                );
                s.latch(reason.clone());
                Err(MotorError::Link(reason))
            }
        }
    }

    fn alarm_text(&self) -> String {
        self.link
            .state()
            .alarm
            .clone()
            .unwrap_or_else(|| "controller in alarm state; unlock ($X) or home ($H)".into())
    }
}

/// The background status period, 1 / `poll_hz` (validated to 1..100 Hz;
/// refused rather than panicking for a config that skipped validation).
fn poll_period(g: &GrblConfig) -> Result<Duration, MotorError> {
    Duration::try_from_secs_f64(1.0 / g.poll_hz).map_err(|_| {
        MotorError::Refused(format!(
            "motors.grbl.poll_hz = {} gives no usable poll period",
            g.poll_hz
        ))
    })
}

fn open_port(path: &str, baud: u32, g: &GrblConfig) -> Result<Box<dyn SerialPort>, MotorError> {
    serialport::new(path, baud)
        .timeout(Duration::from_millis(g.write_timeout_ms))
        .open()
        .map_err(|e| {
            #[cfg(unix)]
            let held = crate::hw::port_holders::describe_holders(path)
                .map(|h| format!(" ({h})"))
                .unwrap_or_default();
            #[cfg(not(unix))]
            let held = "";
            MotorError::Link(format!("cannot open {path} at {baud} baud: {e}{held}"))
        })
}

fn motor_state(state: GrblState, alarm: impl FnOnce() -> String) -> MotorState {
    match state {
        GrblState::Idle => MotorState::Idle,
        GrblState::Run | GrblState::Jog | GrblState::Home | GrblState::Hold(1) => {
            MotorState::Moving
        }
        GrblState::Hold(_) => MotorState::Hold,
        GrblState::Door(n) => MotorState::Alarm(format!("safety door open (Door:{n})")),
        GrblState::Alarm => MotorState::Alarm(alarm()),
        GrblState::Check => MotorState::Alarm("check mode ($C) is on: motion is simulated".into()),
        GrblState::Sleep => MotorState::Alarm("controller asleep; soft reset to wake".into()),
        GrblState::Tool => MotorState::Hold,
    }
}

impl Motors for GrblMotors {
    fn start_move(&mut self, dq_rad: &JointVector) -> Result<JointVector, MotorError> {
        {
            let s = self.link.state();
            if let Some(f) = &s.fault {
                return Err(MotorError::Link(f.clone()));
            }
            if let Some(p) = &s.position_lost {
                return Err(MotorError::PositionUnknown(p.clone()));
            }
        }
        let d = self.map.joint_delta(dq_rad);
        let delta = [d[0], d[1], d[2] * self.grbl.z_units_per_rad];
        let Some(line) = jog_line(delta, self.feed_for(delta)) else {
            return Ok(JointVector::zeros());
        };
        self.link.state().jog_in_flight = true;
        let timeout = self.reply_timeout();
        match self.link.command(&line, timeout) {
            Ok(_) => {}
            Err(e @ LinkError::Fault(_)) => return Err(e.into()),
            Err(e) => {
                self.link.state().jog_in_flight = false;
                // error:9: GRBL refuses jogs while in an alarm state.
                return Err(match e {
                    LinkError::Rejected { code: 9, .. } => {
                        MotorError::Alarm(format!("{e}; {}", self.alarm_text()))
                    }
                    other => other.into(),
                });
            }
        }
        self.fresh_after = Instant::now();
        let (sent, _) = jog_axes(&line).unwrap_or((delta, 0.0));
        Ok(self.motor_from_grbl(sent))
    }

    fn poll(&mut self) -> Result<MotorStatus, MotorError> {
        let report = self.fresh_status()?;
        let (lost, wco) = {
            let s = self.link.state();
            (s.position_lost.is_some(), s.last_wco)
        };
        let state = motor_state(report.state, || self.alarm_text());
        if state == MotorState::Idle {
            self.link.state().jog_in_flight = false;
        }
        let position_rad = if lost {
            None
        } else {
            report
                .machine_position(wco)
                .map(|p| self.motor_from_grbl(p))
        };
        Ok(MotorStatus {
            state,
            position_rad,
        })
    }

    fn stop(&mut self) -> Result<(), MotorError> {
        Ok(self.link.stop_auto()?)
    }

    fn resolution_rad(&self) -> JointVector {
        self.motor_from_grbl([JOG_RESOLUTION; 3]).abs()
    }

    fn describe(&self) -> String {
        format!("grbl {}", self.link.port_name())
    }

    fn is_real(&self) -> bool {
        true
    }

    /// Twice the configured confirmation window plus a second: long enough
    /// for a feed hold to decelerate and the reset that follows it.
    fn confirm_stopped(&mut self) -> Result<(), MotorError> {
        let ms = self
            .grbl
            .stop_confirm_ms
            .saturating_mul(2)
            .saturating_add(1000);
        self.wait_stop_confirmed(Duration::from_millis(ms))
    }

    fn home(&mut self, timeout: Duration) -> Result<Homing, MotorError> {
        self.run_homing_cycle(timeout).map(|()| Homing::Homed)
    }

    fn unlock(&mut self) -> Result<(), MotorError> {
        let timeout = self.reply_timeout();
        self.link.command("$X", timeout)?;
        let mut s = self.link.state();
        s.alarm = None;
        if let Some(p) = s.position_lost.take() {
            tracing::warn!("grbl: operator unlocked; position trusted again after: {p}");
        }
        drop(s);
        self.fresh_after = Instant::now();
        Ok(())
    }

    fn reconnect(&mut self) -> Result<(), MotorError> {
        let Some((path, baud)) = self.path.clone() else {
            return Err(MotorError::Refused(
                "this link was not opened by path; cannot reopen it".into(),
            ));
        };
        // Close the old port first: it is opened exclusively.
        self.link.close();
        let port = open_port(&path, baud, &self.grbl)?;
        let options = self.link_options()?;
        self.link = Link::start(
            port,
            &path,
            options,
            Duration::from_millis(self.grbl.write_timeout_ms),
        )?;
        *lock(&self.stop_slot) = self.link.stop_handle();
        self.notes.clear();
        self.handshake()
    }

    fn raw_status(&self) -> Option<String> {
        self.link
            .state()
            .status
            .as_ref()
            .map(|s| s.report.raw.clone())
    }

    fn notes(&self) -> Vec<String> {
        self.notes.clone()
    }

    fn stopper(&self) -> Option<Stopper> {
        let slot = Arc::clone(&self.stop_slot);
        Some(Arc::new(move || {
            let handle = lock(&slot).clone();
            handle.stop().map_err(MotorError::from)
        }))
    }
}

impl GrblMotors {
    /// Motor radians for GRBL axis values (X mm, Y mm, Z units).
    fn motor_from_grbl(&self, p: [f64; 3]) -> JointVector {
        self.map.motor_delta(&JointVector::new(
            p[0],
            p[1],
            p[2] / self.grbl.z_units_per_rad,
        ))
    }

    fn link_options(&self) -> Result<LinkOptions, MotorError> {
        Ok(LinkOptions {
            poll_period: poll_period(&self.grbl)?,
            silence_timeout: self.silence,
            max_garbage_lines: self.grbl.max_garbage_lines,
            stop_confirm: Duration::from_millis(self.grbl.stop_confirm_ms),
        })
    }
}

impl Drop for GrblMotors {
    fn drop(&mut self) {
        // A dropped driver must not leave a jog running.
        if self.link.state().jog_in_flight {
            let _ = self.link.send_realtime(&[realtime::JOG_CANCEL]);
        }
    }
}
