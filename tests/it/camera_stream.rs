//! A network stream as the camera, against a sender we did not write:
//! FFmpeg's own `ffmpeg` sends a live test pattern over UDP at real-time
//! pace (`-re`), and OpenCV's FFmpeg backend buffers what is not read yet,
//! as a capture device's driver does. Needs the `ffmpeg` program
//! (`scripts/setup.sh` installs it).

use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::sync_channel;
use std::time::{Duration, Instant};

use ctrvs::hw::Camera;
use ctrvs::hw::camera::{self, OpenCvCamera};
use ctrvs::record::SharedLog;
use ctrvs::runtime::EventSink;
use ctrvs::runtime::capture::CaptureTask;
use ctrvs::runtime::safety::StopLatch;
use ctrvs::runtime::telemetry::CaptureStats;
use ctrvs::runtime::workers::Workers;

/// The sender's frame rate.
const SENT_FPS: f64 = 50.0;

/// `ffmpeg` sending a 50 fps test pattern to `port` until killed.
struct Sender(Child);

impl Sender {
    fn start(port: u16) -> Sender {
        let child = Command::new("ffmpeg")
            .args([
                "-hide_banner",
                "-loglevel",
                "error",
                "-re",
                "-f",
                "lavfi",
                "-i",
            ])
            .arg(format!("testsrc2=size=320x240:rate={SENT_FPS}"))
            .args([
                "-c:v",
                "mpeg2video",
                "-q:v",
                "4",
                "-g",
                "10",
                "-f",
                "mpegts",
            ])
            .arg(format!("udp://127.0.0.1:{port}?pkt_size=1316"))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("ffmpeg: {e} (install it: bash scripts/setup.sh)"));
        Sender(child)
    }
}

impl Drop for Sender {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A UDP port nothing listens on now.
fn free_udp_port() -> u16 {
    let socket = std::net::UdpSocket::bind("127.0.0.1:0").expect("a UDP port");
    socket.local_addr().expect("its address").port()
}

/// Runs the capture task on the stream for `run`, read with `camera.fps`
/// giving `read_period`; returns each frame's stamp in seconds since the
/// first frame's, in order.
fn stamps_of_a_stream(read_period: Duration, run: Duration) -> Vec<f64> {
    let port = free_udp_port();
    let _sender = Sender::start(port);
    let camera = OpenCvCamera::open_stream(&format!("udp://127.0.0.1:{port}"))
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(camera.is_live(), "a stream keeps its own clock");
    let (tx, rx) = sync_channel(4096);
    let (ev_tx, _ev_rx) = tokio::sync::mpsc::channel(64);
    let quit = Arc::new(AtomicBool::new(false));
    let (latch, _stops) = StopLatch::new();
    let workers = Workers::new(latch, SharedLog::none(), quit.clone(), None);
    let handle = CaptureTask {
        camera: Box::new(camera),
        period: read_period,
        settle_frames: 2,
        out: tx,
        stats: Arc::new(CaptureStats::default()),
        events: EventSink::new(ev_tx),
        quit: quit.clone(),
    }
    .spawn(&workers)
    .expect("capture thread");
    std::thread::sleep(run);
    quit.store(true, Ordering::Relaxed);
    let _ = handle.join();
    let stamps: Vec<Instant> = rx.try_iter().map(|(_, stamp)| stamp).collect();
    let first = *stamps.first().expect("frames from the stream");
    stamps.iter().map(|s| (*s - first).as_secs_f64()).collect()
}

#[test]
fn a_stream_read_slower_than_it_is_sent_still_delivers_frames_as_they_come() {
    // Read at 10 fps, as `camera.fps = 10` would pace a file, a 50 fps
    // stream falls 80 ms further behind with every frame: after 3 s of
    // reads, frames are 2.4 s old. Read as it delivers, the n-th frame
    // arrives n / 50 s after the first, give or take the network's jitter.
    let stamps = stamps_of_a_stream(Duration::from_millis(100), Duration::from_secs(3));
    // FFmpeg hands on at once what it buffered while probing the stream
    // at open (about 0.4 s of frames here): measure from 1 s on.
    let skip = stamps
        .iter()
        .position(|s| *s >= 1.0)
        .unwrap_or(stamps.len());
    assert!(
        stamps.len() > skip + 10,
        "frames read in 3 s: {} ({skip} in the first second)",
        stamps.len()
    );
    let behind = |n: usize| stamps[n] - n as f64 / SENT_FPS;
    let drift = behind(stamps.len() - 1) - behind(skip);
    println!(
        "{} frames in 3 s; the reader fell {drift:.3} s behind the sender",
        stamps.len()
    );
    assert!(
        drift.abs() < 0.3,
        "the reader fell {drift:.2} s behind the sender over {} frames",
        stamps.len() - skip
    );
    assert!(stamps.len() > 100, "frames read in 3 s: {}", stamps.len());
}

#[test]
fn a_stream_that_cannot_connect_is_one_line_naming_the_url() {
    // A TCP port nothing listens on: refused at once.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a TCP port");
    let url = format!("tcp://127.0.0.1:{port}");
    let start = Instant::now();
    let err = match OpenCvCamera::open_stream(&url) {
        Ok(_) => panic!("{url}: opened with nothing listening"),
        Err(e) => e.to_string(),
    };
    assert!(err.contains(&url), "{err}");
    assert!(!err.contains('\n'), "{err}");
    assert!(
        start.elapsed() < Duration::from_millis(camera::STREAM_OPEN_TIMEOUT_MS as u64 + 2000),
        "took {:?}",
        start.elapsed()
    );
}

#[test]
fn a_stream_whose_sender_stops_and_comes_back_is_read_again() {
    let port = free_udp_port();
    let url = format!("udp://127.0.0.1:{port}");
    let sender = Sender::start(port);
    let mut camera = OpenCvCamera::open_stream(&url).unwrap_or_else(|e| panic!("{e}"));
    for _ in 0..5 {
        camera.grab().unwrap_or_else(|e| panic!("{e}"));
    }
    drop(sender);
    // What was buffered still comes; then the read times out (2 s) and
    // opening the stream again finds no sender (5 s): one line saying
    // both, not the end of the video.
    let gone = Instant::now();
    let err = loop {
        match camera.grab() {
            Ok(_) => assert!(
                gone.elapsed() < Duration::from_secs(10),
                "frames 10 s after the sender stopped"
            ),
            Err(e) => break e.to_string(),
        }
    };
    assert!(
        err.contains("no frame") && err.contains("opening it again failed"),
        "{err}"
    );
    assert!(
        !err.contains('\n') && !err.contains("camera: camera"),
        "{err}"
    );
    let _sender = Sender::start(port);
    let deadline = Instant::now() + Duration::from_secs(20);
    let frame = loop {
        match camera.grab() {
            Ok(Some(frame)) => break frame,
            Ok(None) => {}
            Err(e) => assert!(
                Instant::now() < deadline,
                "no frame 20 s after the sender came back: {e}"
            ),
        }
    };
    assert!(frame.index >= 5, "frame numbers go on: {}", frame.index);
}
