//! The capture task: grabs frames on its own thread (OpenCV capture
//! blocks) and hands them to detection through a queue of one that refuses
//! when full, so a slow detector drops frames instead of building a backlog
//! of stale ones.
//!
//! Each frame goes out with the instant from which it shows the scene: the
//! control loop takes the first frame stamped after a move ended as the
//! frame that shows the move. A file or the simulation is read on this
//! task's clock (`camera.fps`) and stamped when its read began. A live
//! device ([`Camera::is_live`]) is read as fast as it delivers: pacing it
//! with sleeps lets its driver queue frames, and each read then returns a
//! frame one or more periods older than the read. Even read at once, a
//! frame may have waited in the driver, so a live frame is stamped with
//! the start of the read `camera.settle_frames` reads before its own: it
//! counts as seen after a move only when that many frames were read after
//! the move.

use std::collections::VecDeque;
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
    /// The read period of a file or the simulation (unused for a live
    /// device, which keeps its own).
    pub period: Duration,
    /// Live devices: reads between a frame's read and its stamp.
    pub settle_frames: usize,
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
        let live = self.camera.is_live();
        let mut stamps = Stamps::new(if live { self.settle_frames } else { 0 });
        let mut next = Instant::now();
        let mut last_error: Option<(String, Instant)> = None;
        while !self.quit.load(Ordering::Relaxed) {
            let read_at = Instant::now();
            match self.camera.grab() {
                Ok(Some(frame)) => {
                    self.stats.frames.fetch_add(1, Ordering::Relaxed);
                    if last_error.take().is_some() {
                        self.events
                            .log(format!("camera: {}: frames again", self.camera.describe()));
                    }
                    let Some(grabbed_at) = stamps.read(read_at) else {
                        // Not yet `settle_frames` reads since the start
                        // or a failed read: nothing to stamp it with.
                        self.stats.dropped.fetch_add(1, Ordering::Relaxed);
                        continue;
                    };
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
                    // A source that stays down fails every read: say so
                    // when it starts and then every 10 s, not 5 times a
                    // second.
                    let text = e.to_string();
                    let repeat = last_error.as_ref().is_some_and(|(said, at)| {
                        *said == text && at.elapsed() < Duration::from_secs(10)
                    });
                    if !repeat {
                        self.events.log(text.clone());
                        last_error = Some((text, Instant::now()));
                    }
                    // A live source queues frames while we wait here:
                    // count `settle_frames` reads afresh before stamping.
                    stamps.clear();
                    std::thread::sleep(Duration::from_millis(200));
                }
            }
            if live {
                continue;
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

/// The start instants of the last reads, to stamp a frame with the read
/// `settle` reads before its own.
struct Stamps {
    settle: usize,
    starts: VecDeque<Instant>,
}

impl Stamps {
    fn new(settle: usize) -> Self {
        Stamps {
            settle,
            starts: VecDeque::with_capacity(settle + 1),
        }
    }

    /// Records a read that began at `at` and delivered a frame; its stamp,
    /// or `None` while fewer than `settle` reads came before it.
    fn read(&mut self, at: Instant) -> Option<Instant> {
        self.starts.push_back(at);
        if self.starts.len() > self.settle + 1 {
            self.starts.pop_front();
        }
        (self.starts.len() == self.settle + 1).then(|| self.starts[0])
    }

    fn clear(&mut self) {
        self.starts.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::locks::lock;
    use crate::record::SharedLog;
    use crate::runtime::safety::StopLatch;
    use opencv::core::Mat;
    use std::sync::Mutex;
    use std::sync::mpsc::sync_channel;

    /// A camera with its own clock and a driver queue, as a V4L2 device
    /// behind OpenCV: a frame is exposed during each `period` and ends up
    /// in the queue unless the queue is full (then the driver drops it);
    /// `grab` takes the oldest queued frame, or waits for the next one.
    struct QueuedDevice {
        start: Instant,
        period: Duration,
        depth: usize,
        /// Frames exposed so far (the next one's number).
        exposed: u64,
        queue: VecDeque<u64>,
        /// When each delivered frame's exposure began.
        exposure: Arc<Mutex<Vec<(u64, Instant)>>>,
        /// Grabs so far, and the grab before which the reading thread is
        /// held up (descheduled, as on a loaded machine) for `hold`.
        grabs: u64,
        held_at: u64,
        hold: Duration,
    }

    impl QueuedDevice {
        fn exposure_start(&self, n: u64) -> Instant {
            self.start + self.period * n as u32
        }

        /// Frames whose exposure ended by `now` go into the driver queue.
        fn fill(&mut self, now: Instant) {
            while self.exposure_start(self.exposed + 1) <= now {
                if self.queue.len() < self.depth {
                    self.queue.push_back(self.exposed);
                }
                self.exposed += 1;
            }
        }
    }

    impl Camera for QueuedDevice {
        fn grab(&mut self) -> Result<Option<Frame>, CameraError> {
            self.grabs += 1;
            if self.grabs == self.held_at {
                std::thread::sleep(self.hold);
            }
            self.fill(Instant::now());
            if self.queue.is_empty() {
                let ready = self.exposure_start(self.exposed + 1);
                std::thread::sleep(ready.saturating_duration_since(Instant::now()));
                self.fill(Instant::now().max(ready));
            }
            let n = self.queue.pop_front().expect("a frame after the wait");
            let began = self.exposure_start(n);
            lock(&self.exposure).push((n, began));
            Ok(Some(Frame {
                image: Mat::default(),
                index: n,
                truth: None,
                sim_marker: Some((n as f64, 0.0)),
            }))
        }

        fn describe(&self) -> String {
            "queued device".into()
        }

        fn is_live(&self) -> bool {
            true
        }
    }

    /// Runs the capture task for 400 ms on a device that exposes a frame
    /// every 10 ms into a driver queue of `depth`, read with `camera.fps`
    /// giving `read_period`, the reading thread held up for 60 ms before
    /// its 10th grab; returns, per frame handed on, how long before its
    /// stamp its exposure began (negative: it began after the stamp, as it
    /// must).
    fn exposure_before_stamp(read_period: Duration, depth: usize, settle: usize) -> Vec<f64> {
        let exposure = Arc::new(Mutex::new(Vec::new()));
        let device = QueuedDevice {
            start: Instant::now(),
            period: Duration::from_millis(10),
            depth,
            exposed: 0,
            queue: VecDeque::new(),
            exposure: exposure.clone(),
            grabs: 0,
            held_at: 10,
            hold: Duration::from_millis(60),
        };
        let (tx, rx) = sync_channel(64);
        let (ev_tx, _ev_rx) = tokio::sync::mpsc::channel(64);
        let quit = Arc::new(AtomicBool::new(false));
        let (latch, _stops) = StopLatch::new();
        let workers = Workers::new(latch, SharedLog::none(), quit.clone(), None);
        let handle = CaptureTask {
            camera: Box::new(device),
            period: read_period,
            settle_frames: settle,
            out: tx,
            stats: Arc::new(CaptureStats::default()),
            events: EventSink::new(ev_tx),
            quit: quit.clone(),
        }
        .spawn(&workers)
        .expect("capture thread");
        std::thread::sleep(Duration::from_millis(400));
        quit.store(true, Ordering::Relaxed);
        let _ = handle.join();
        let began: std::collections::HashMap<u64, Instant> =
            lock(&exposure).iter().copied().collect();
        rx.try_iter()
            .map(|(frame, stamp)| {
                let b = began[&frame.index];
                if stamp >= b {
                    (stamp - b).as_secs_f64() * 1e3
                } else {
                    -(b - stamp).as_secs_f64() * 1e3
                }
            })
            .collect()
    }

    #[test]
    fn a_live_frame_is_never_stamped_after_its_exposure_began() {
        // Read at the default 30 fps a 100 fps device would fill its
        // queue, and with the read's own instant as the stamp every frame
        // would have begun 20-40 ms before it: the first frame after a
        // move would show the robot before the move ended.
        //
        // When a read begins, at most `depth` frames wait in the queue and
        // one is being exposed; the reads after it take the oldest first,
        // so the frame of the `depth + 1`-th read after it began its
        // exposure after that read began, however late the thread ran.
        // With settle_frames = depth + 1 this holds whatever the load on
        // the machine: a driver that honours the request for one buffer
        // needs the default 2, one that keeps OpenCV's 4 needs 5. The
        // thread is held up for 60 ms (six frames) on purpose; the
        // machine's own load may hold it up more.
        for (depth, settle) in [(1, 2), (4, 5)] {
            for read_period in [Duration::from_millis(33), Duration::from_millis(10)] {
                let late = exposure_before_stamp(read_period, depth, settle);
                assert!(late.len() > 10, "frames handed on: {}", late.len());
                let worst = late.iter().copied().fold(f64::MIN, f64::max);
                assert!(
                    worst <= 0.0,
                    "a frame began {worst:.1} ms before its stamp (queue of {depth}, \
                     settle {settle}, read every {read_period:?})"
                );
            }
        }
    }

    #[test]
    fn stamps_are_the_read_settle_reads_before_and_none_until_there() {
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        let mut stamps = Stamps::new(2);
        assert_eq!(stamps.read(at(0)), None);
        assert_eq!(stamps.read(at(10)), None);
        assert_eq!(stamps.read(at(20)), Some(at(0)));
        assert_eq!(stamps.read(at(30)), Some(at(10)));
        stamps.clear();
        assert_eq!(stamps.read(at(40)), None);
        let mut own = Stamps::new(0);
        assert_eq!(own.read(at(50)), Some(at(50)));
    }
}
