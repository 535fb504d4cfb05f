//! What the tasks publish for the UI: latest values (tokio `watch`) and
//! bounded ring buffers for the charts. The UI samples them at its own rate
//! and never blocks a task.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::servo::Pixel;
use crate::units::JointVector;

use tokio::sync::mpsc;

use super::api::RuntimeEvent;
use super::safety::lock;

/// A bounded ring buffer shared between one writer and the UI.
#[derive(Clone)]
pub struct Ring {
    cap: usize,
    buf: Arc<Mutex<VecDeque<f64>>>,
}

impl Ring {
    pub fn new(cap: usize) -> Self {
        Self {
            cap: cap.max(1),
            buf: Arc::new(Mutex::new(VecDeque::with_capacity(cap))),
        }
    }

    pub fn push(&self, v: f64) {
        let mut b = lock(&self.buf);
        if b.len() >= self.cap {
            b.pop_front();
        }
        b.push_back(v);
    }

    pub fn clear(&self) {
        lock(&self.buf).clear();
    }

    /// A copy, oldest first.
    pub fn values(&self) -> Vec<f64> {
        lock(&self.buf).iter().copied().collect()
    }
}

/// A small RGB copy of the latest frame for the camera panel.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Thumbnail {
    pub width: usize,
    pub height: usize,
    /// Row-major RGB, `width * height * 3` bytes.
    pub rgb: Vec<u8>,
    /// Size of the frame it was taken from, pixels.
    pub source_size: (f64, f64),
}

/// The detect task's latest result.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Observation {
    /// Frame counter of the source.
    pub frame: u64,
    /// When the frame was grabbed (the control loop only trusts frames
    /// grabbed after its last move finished).
    pub grabbed_at: Option<Instant>,
    pub marker: Option<Pixel>,
    /// The marker's contour, full-frame pixels (empty when unknown).
    pub contour: Vec<(i32, i32)>,
    pub detect_ms: f64,
    /// What the frame showed ([`crate::hw::Frame::fingerprint`]), for the
    /// frozen-feed check after each move.
    pub fingerprint: Option<u64>,
    /// Consecutive frames without a marker.
    pub lost_frames: u32,
    /// Detector error on this frame, if any.
    pub error: Option<String>,
}

/// The motor task's latest state.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MotorTelemetry {
    pub describe: String,
    /// Motor radians from zero.
    pub position_rad: Option<JointVector>,
    /// Joint units (mm, mm, rad).
    pub q: Option<JointVector>,
    /// Last successful exchange with the controller.
    pub last_ok: Option<Instant>,
    pub last_error: Option<String>,
    pub moves: u64,
    pub stops: u64,
}

/// What the control loop is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Activity {
    #[default]
    Idle,
    Jog,
    Init,
    Servo,
}

/// The control task's latest state.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ControlTelemetry {
    pub activity: Activity,
    pub law: String,
    pub step: usize,
    pub target: Option<Pixel>,
    pub reference: Option<Pixel>,
    pub error_px: f64,
    /// Row-major 2x3 estimate, pixels per motor radian.
    pub jacobian: Option<[f64; 6]>,
    pub cond: f64,
    pub kappa: f64,
    pub pso_iterations: usize,
    pub last_dq: JointVector,
    /// Init progress (moves done, moves in all).
    pub init_progress: (usize, usize),
    /// Trajectory quality so far (Eq. 28), when servoing has steps.
    pub quality: Option<f64>,
    pub steps_per_s: f64,
}

/// Counters of the capture task.
#[derive(Default)]
pub struct CaptureStats {
    pub frames: AtomicU64,
    pub dropped: AtomicU64,
}

impl CaptureStats {
    pub fn frames(&self) -> u64 {
        self.frames.load(Ordering::Relaxed)
    }
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// Everything the UI draws from the runtime, copied out at one instant.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Snapshot {
    /// Mock, real, or real motors with the simulated camera.
    pub rig: crate::hw::RigKind,
    pub observation: Observation,
    pub motors: MotorTelemetry,
    pub control: ControlTelemetry,
    pub thumbnail: Option<Thumbnail>,
    pub error_history: Vec<f64>,
    pub cond_history: Vec<f64>,
    /// Milliseconds since the last good motor exchange.
    pub link_age_ms: Option<u64>,
    pub frames: u64,
    pub dropped_frames: u64,
    pub loop_hz: f64,
    /// The run log, when recording.
    pub record_path: Option<String>,
    /// Rows the run log could not write (a full disk): shown, never silent.
    pub record_failure: Option<crate::record::WriteFailure>,
    /// Commands refused because a queue was full.
    pub refused_commands: u64,
}

/// Events per second over a recent window, from (time, running count) samples.
#[derive(Debug, Clone)]
pub struct RateWindow {
    span: Duration,
    samples: VecDeque<(Instant, u64)>,
}

impl RateWindow {
    pub fn new(span: Duration) -> Self {
        Self {
            span,
            samples: VecDeque::new(),
        }
    }

    /// Adds the sample (`now`, `count`) and returns the rate since the
    /// oldest sample still within the window (0 until there are two).
    pub fn rate(&mut self, now: Instant, count: u64) -> f64 {
        self.samples.push_back((now, count));
        // Keep one sample at or beyond the span, so the window is full.
        while self.samples.len() > 2
            && self
                .samples
                .get(1)
                .is_some_and(|(t, _)| now.duration_since(*t) >= self.span)
        {
            self.samples.pop_front();
        }
        match self.samples.front() {
            Some((t0, c0)) if now > *t0 => {
                count.saturating_sub(*c0) as f64 / now.duration_since(*t0).as_secs_f64()
            }
            _ => 0.0,
        }
    }
}

/// Reports to the UI; a full queue drops the report (and counts it) rather
/// than blocking a task.
#[derive(Clone)]
pub struct EventSink {
    tx: mpsc::Sender<RuntimeEvent>,
    dropped: Arc<AtomicU64>,
}

impl EventSink {
    pub fn new(tx: mpsc::Sender<RuntimeEvent>) -> Self {
        Self {
            tx,
            dropped: Arc::new(AtomicU64::new(0)),
        }
    }

    pub fn send(&self, ev: RuntimeEvent) {
        if self.tx.try_send(ev).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    pub fn log(&self, line: String) {
        tracing::info!("{line}");
        self.send(RuntimeEvent::Log(line));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_follows_the_recent_window_not_the_start() {
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        let mut w = RateWindow::new(Duration::from_secs(2));
        assert_eq!(w.rate(at(0), 0), 0.0);
        // 30 per second for 10 s ...
        let mut n = 0;
        for ms in (100..=10_000).step_by(100) {
            n += 3;
            w.rate(at(ms), n);
        }
        assert!((w.rate(at(10_000), n) - 30.0).abs() < 1.0);
        // ... then a stall: the rate falls to 0 within the window, where an
        // average since the start would still say ~25.
        let stalled = w.rate(at(12_500), n);
        assert!(stalled < 1e-9, "{stalled}");
    }
}
