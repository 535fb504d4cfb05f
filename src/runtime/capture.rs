//! The capture task: grabs frames at the source's rate on its own thread
//! (OpenCV capture blocks) and hands them to detection through a queue of
//! one that refuses when full, so a slow detector drops frames instead of
//! building a backlog of stale ones.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::hw::{Camera, CameraError, Frame};

use super::EventSink;
use super::telemetry::CaptureStats;
use super::workers::Workers;

pub struct CaptureTask {
    pub camera: Box<dyn Camera>,
    pub period: Duration,
    pub out: SyncSender<(Frame, Instant)>,
    pub stats: Arc<CaptureStats>,
    pub events: EventSink,
    pub quit: Arc<AtomicBool>,
}

impl CaptureTask {
    pub fn spawn(self, workers: &Workers) -> std::io::Result<JoinHandle<()>> {
        workers.spawn("capture", self, Self::run)
    }

    /// Runs until quit. At the end of a video it idles (the marker-lost
    /// watchdog stops any motion) rather than returning, because a worker
    /// that returns before quit is a failure.
    fn run(&mut self) -> Result<(), String> {
        let mut next = Instant::now();
        while !self.quit.load(Ordering::Relaxed) {
            let grabbed_at = Instant::now();
            match self.camera.grab() {
                Ok(Some(frame)) => {
                    self.stats.frames.fetch_add(1, Ordering::Relaxed);
                    match self.out.try_send((frame, grabbed_at)) {
                        Ok(()) => {}
                        Err(TrySendError::Full(_)) => {
                            self.stats.dropped.fetch_add(1, Ordering::Relaxed);
                        }
                        Err(TrySendError::Disconnected(_)) => {
                            return Err("the detect task stopped taking frames".into());
                        }
                    }
                }
                Ok(None) => {
                    self.stats.dropped.fetch_add(1, Ordering::Relaxed);
                }
                Err(CameraError::EndOfStream) => {
                    self.events.log("camera: end of video".to_string());
                    while !self.quit.load(Ordering::Relaxed) {
                        std::thread::sleep(Duration::from_millis(20));
                    }
                    return Ok(());
                }
                Err(e) => {
                    self.events.log(format!("{e}"));
                    std::thread::sleep(Duration::from_millis(200));
                }
            }
            next += self.period;
            let now = Instant::now();
            if next > now {
                std::thread::sleep(next - now);
            } else {
                next = now;
            }
        }
        Ok(())
    }
}
