//! The camera interface, and the OpenCV capture behind it (device index or
//! video file).
//!
//! OpenCV logs its own multi-line warnings and exception texts on stderr
//! (GStreamer, the image-sequence backend, decoders) while it tries each
//! backend on a source; they would bury our one-line errors and, in the
//! console, the screen. [`silence_opencv_logs`] turns them off; every
//! failure OpenCV reports still reaches us as a `Result`.

use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio::{self, VideoCapture};

use crate::sim::GroundTruth;

/// One captured frame.
#[derive(Debug, Clone)]
pub struct Frame {
    /// BGR 8-bit image; empty in geometry-only simulation.
    pub image: Mat,
    /// Frame counter from the source, starting at 0.
    pub index: u64,
    /// Simulation only: where the marker really is.
    pub truth: Option<GroundTruth>,
    /// Simulation only: the projected marker plus configured detection noise,
    /// `None` when out of view. The geometry-only detector reports this.
    pub sim_marker: Option<(f64, f64)>,
}

impl Frame {
    /// A 64-bit fingerprint of what the frame shows: its image's bytes, or
    /// in geometry-only simulation the simulated detection. A live sensor
    /// never repeats one (its noise changes every pixel); a frozen feed
    /// does (`runtime::frozen_feed`). `None` when there is nothing to show.
    pub fn fingerprint(&self) -> Option<u64> {
        if self.image.empty() {
            let (u, v) = self.sim_marker?;
            return Some(fnv1a(fnv1a(FNV_OFFSET, u.to_bits()), v.to_bits()));
        }
        let continuous;
        let image = if self.image.is_continuous() {
            &self.image
        } else {
            continuous = self.image.try_clone().ok()?;
            &continuous
        };
        let bytes = image.data_bytes().ok()?;
        // Four interleaved lanes: one lane's multiply chain bounds the speed
        // (0.20 ms a 720x576 frame against 0.054 ms, `cargo bench --bench
        // detect -- frame-fingerprint`). Each step is a bijection of the
        // lane given its word, so any one changed byte changes the result.
        let mut blocks = bytes.chunks_exact(32);
        let mut lanes = [FNV_OFFSET, FNV_OFFSET ^ 1, FNV_OFFSET ^ 2, FNV_OFFSET ^ 3];
        for block in blocks.by_ref() {
            for (lane, word) in lanes.iter_mut().zip(block.chunks_exact(8)) {
                let mut a = [0u8; 8];
                a.copy_from_slice(word);
                *lane = fnv1a(*lane, u64::from_le_bytes(a));
            }
        }
        let h = lanes.into_iter().fold(FNV_OFFSET, fnv1a);
        Some(
            blocks
                .remainder()
                .iter()
                .fold(h, |h, b| fnv1a(h, u64::from(*b))),
        )
    }
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

/// One step of FNV-1a over a 64-bit word (odd multiplier: a bijection).
fn fnv1a(h: u64, word: u64) -> u64 {
    (h ^ word).wrapping_mul(0x0000_0100_0000_01b3)
}

/// Why a capture failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    #[error("camera: {0}")]
    Device(String),
    #[error("camera: end of video")]
    EndOfStream,
}

/// A source of frames. `Ok(None)` is a dropped frame (try again).
pub trait Camera: Send {
    fn grab(&mut self) -> Result<Option<Frame>, CameraError>;
    fn describe(&self) -> String;
    /// A live device keeps its own clock: `grab` waits for its next frame,
    /// and frames it captured while nobody read wait in its driver's queue
    /// (OpenCV's V4L2 backend asks for 4 buffers). The capture task reads
    /// such a source as fast as it delivers, never paced by sleeps, and
    /// counts a frame as grabbed only `camera.settle_frames` reads later
    /// (`runtime::capture`). Files and the simulation are read on the
    /// capture task's clock and never queue.
    fn is_live(&self) -> bool {
        false
    }
}

/// Turns OpenCV's own logging off (process-wide, idempotent, cheap). Called
/// by every [`OpenCvCamera`] constructor and by the commands that read
/// images, before OpenCV is first used.
pub fn silence_opencv_logs() {
    // Only fails if OpenCV rejects the level, which it does not for SILENT;
    // logging would then merely stay on.
    let _ = opencv::core::set_log_level(opencv::core::LogLevel::LOG_LEVEL_SILENT);
}

/// Runs `f` with standard error sent to /dev/null. OpenCV's AVI reader
/// prints a broken header's complaint there itself ("Unexpected element.
/// Expected: LIST. Got: ."), past its log level, before the one line we
/// print about the file. Only a file's opening is wrapped: it happens
/// before the console's workers start, so no other line can be lost.
#[cfg(unix)]
fn without_stderr<T>(f: impl FnOnce() -> T) -> T {
    use std::os::fd::AsRawFd;
    const STDERR: i32 = 2;
    let null = std::fs::OpenOptions::new().write(true).open("/dev/null");
    let saved = nix::unistd::dup(STDERR);
    let muted = match (&null, saved) {
        (Ok(null), Ok(_)) => nix::unistd::dup2(null.as_raw_fd(), STDERR).is_ok(),
        _ => false,
    };
    let out = f();
    if let Ok(saved) = saved {
        if muted {
            let _ = nix::unistd::dup2(saved, STDERR);
        }
        let _ = nix::unistd::close(saved);
    }
    out
}

#[cfg(not(unix))]
fn without_stderr<T>(f: impl FnOnce() -> T) -> T {
    f()
}

/// Why `path` cannot be a video file, before OpenCV is asked: OpenCV's
/// answer for a missing file, a folder or a device is "not a readable video"
/// after trying every backend.
fn check_video_file(path: &std::path::Path) -> Result<(), CameraError> {
    let shown = path.display();
    match std::fs::metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            // `source = "0"` is a file name; the device is `source = 0`.
            let digits = path.to_str().is_some_and(|p| p.parse::<u32>().is_ok());
            let hint = if digits {
                format!(" (for capture device {shown} write source = {shown}, without quotes)")
            } else {
                String::new()
            };
            Err(CameraError::Device(format!("{shown}: no such file{hint}")))
        }
        Err(e) => Err(CameraError::Device(format!(
            "{shown}: cannot read: {}",
            e.to_string().to_lowercase()
        ))),
        Ok(m) if !m.is_file() => Err(CameraError::Device(format!("{shown}: not a regular file"))),
        Ok(_) => Ok(()),
    }
}

/// OpenCV `VideoCapture` over a device index, a video file or a network
/// stream.
pub struct OpenCvCamera {
    capture: VideoCapture,
    name: String,
    index: u64,
    /// How to open a live source again; `None` for a file.
    live: Option<LiveSource>,
}

/// A source with its own clock, opened again when it stops delivering.
#[derive(Debug, Clone)]
enum LiveSource {
    Device { index: i32, width: u32, height: u32 },
    Stream(String),
}

impl LiveSource {
    /// The opened capture, or why not (one line naming the source).
    fn open(&self) -> Result<VideoCapture, String> {
        match self {
            LiveSource::Device {
                index,
                width,
                height,
            } => device_capture(*index, *width, *height),
            LiveSource::Stream(url) => stream_capture(url),
        }
    }
}

/// How long opening a stream may take before it is refused, and how long
/// one read may wait: FFmpeg would otherwise wait for ever on a sender
/// that is not there.
pub const STREAM_OPEN_TIMEOUT_MS: i32 = 5000;
pub const STREAM_READ_TIMEOUT_MS: i32 = 2000;

fn device_capture(index: i32, width: u32, height: u32) -> Result<VideoCapture, String> {
    let err = |e: opencv::Error| format!("device {index}: {}", e.message);
    let mut capture = VideoCapture::new(index, videoio::CAP_ANY).map_err(err)?;
    if !capture.is_opened().map_err(err)? {
        return Err(format!("device {index} could not be opened"));
    }
    // Best effort: a device that cannot do this resolution keeps its own.
    let _ = capture.set(videoio::CAP_PROP_FRAME_WIDTH, f64::from(width));
    let _ = capture.set(videoio::CAP_PROP_FRAME_HEIGHT, f64::from(height));
    // Best effort too: one driver buffer instead of OpenCV's four, so a
    // frame waits at most one period in the driver; a driver that ignores
    // this is covered by `camera.settle_frames`.
    let _ = capture.set(videoio::CAP_PROP_BUFFERSIZE, 1.0);
    Ok(capture)
}

fn stream_capture(url: &str) -> Result<VideoCapture, String> {
    let err = |e: opencv::Error| format!("{url}: {}", e.message);
    let params = opencv::core::Vector::<i32>::from_slice(&[
        videoio::CAP_PROP_OPEN_TIMEOUT_MSEC,
        STREAM_OPEN_TIMEOUT_MS,
        videoio::CAP_PROP_READ_TIMEOUT_MSEC,
        STREAM_READ_TIMEOUT_MS,
    ]);
    let capture =
        VideoCapture::from_file_with_params(url, videoio::CAP_FFMPEG, &params).map_err(err)?;
    if !capture.is_opened().map_err(err)? {
        return Err(format!(
            "{url}: no video stream within {STREAM_OPEN_TIMEOUT_MS} ms (is the sender running? is the URL right?)"
        ));
    }
    Ok(capture)
}

impl OpenCvCamera {
    pub fn open_device(index: i32, width: u32, height: u32) -> Result<Self, CameraError> {
        Self::open_live(
            LiveSource::Device {
                index,
                width,
                height,
            },
            format!("device {index}"),
        )
    }

    /// Opens a network stream (`rtsp://`, `udp://`, `http://`, ...)
    /// through OpenCV's FFmpeg backend. A stream is live: its sender keeps
    /// the clock and FFmpeg buffers what is not read yet, so it is read as
    /// a capture device is ([`Camera::is_live`]).
    pub fn open_stream(url: &str) -> Result<Self, CameraError> {
        Self::open_live(LiveSource::Stream(url.to_string()), url.to_string())
    }

    fn open_live(source: LiveSource, name: String) -> Result<Self, CameraError> {
        silence_opencv_logs();
        Ok(Self {
            capture: source.open().map_err(CameraError::Device)?,
            name,
            index: 0,
            live: Some(source),
        })
    }

    /// Opens a video file; a missing file, a folder or a device is refused
    /// before OpenCV sees it, and anything OpenCV cannot decode (a text
    /// file, say) is one line, "not a readable video".
    pub fn open_file(path: &std::path::Path) -> Result<Self, CameraError> {
        silence_opencv_logs();
        check_video_file(path)?;
        let shown = path.display().to_string();
        let err = |e: opencv::Error| CameraError::Device(format!("{shown}: {}", e.message));
        let capture =
            without_stderr(|| VideoCapture::from_file(path, videoio::CAP_ANY)).map_err(err)?;
        if !capture.is_opened().map_err(err)? {
            return Err(CameraError::Device(format!(
                "{shown}: not a readable video"
            )));
        }
        Ok(Self {
            capture,
            name: shown,
            index: 0,
            live: None,
        })
    }

    /// A live source that delivered no frame: FFmpeg does not read on after
    /// a timed-out read, and a device that was unplugged must be opened
    /// afresh, so the source is opened again (the old capture is released
    /// first: a UDP stream binds the same port).
    fn reconnect(&mut self, source: &LiveSource) -> CameraError {
        let _ = self.capture.release();
        let why = format!("{}: no frame (is it still sending?)", self.name);
        match source.open() {
            Ok(capture) => {
                self.capture = capture;
                CameraError::Device(format!("{why}; opened it again"))
            }
            Err(e) => CameraError::Device(format!("{why}; opening it again failed: {e}")),
        }
    }
}

impl Camera for OpenCvCamera {
    fn grab(&mut self) -> Result<Option<Frame>, CameraError> {
        let mut image = Mat::default();
        let ok = self
            .capture
            .read(&mut image)
            .map_err(|e| CameraError::Device(format!("{}: {}", self.name, e.message)))?;
        if !ok || image.empty() {
            // A file has ended; a device or a stream has only stopped
            // sending for now (a cable, the sender restarting).
            return Err(match self.live.clone() {
                Some(source) => self.reconnect(&source),
                None => CameraError::EndOfStream,
            });
        }
        let frame = Frame {
            image,
            index: self.index,
            truth: None,
            sim_marker: None,
        };
        self.index += 1;
        Ok(Some(frame))
    }

    fn describe(&self) -> String {
        self.name.clone()
    }

    fn is_live(&self) -> bool {
        self.live.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame_of(bytes: &[u8], cols: i32) -> Frame {
        let flat = Mat::from_slice(bytes).unwrap_or_else(|e| panic!("{e}"));
        let image = flat
            .reshape(1, bytes.len() as i32 / cols)
            .and_then(|m| m.try_clone())
            .unwrap_or_else(|e| panic!("{e}"));
        Frame {
            image,
            index: 0,
            truth: None,
            sim_marker: None,
        }
    }

    #[test]
    fn any_one_changed_byte_changes_the_fingerprint_and_equal_images_share_it() {
        // 7 x 11 bytes: four-lane blocks and a remainder.
        let bytes: Vec<u8> = (0..77u8).map(|b| b.wrapping_mul(37)).collect();
        let base = frame_of(&bytes, 11).fingerprint();
        assert!(base.is_some());
        assert_eq!(frame_of(&bytes, 11).fingerprint(), base);
        for i in [0, 7, 8, 31, 32, 63, 64, 76] {
            let mut changed = bytes.clone();
            changed[i] ^= 1;
            assert_ne!(frame_of(&changed, 11).fingerprint(), base, "byte {i}");
        }
    }

    #[test]
    fn a_frame_with_nothing_to_show_has_no_fingerprint() {
        let empty = Frame {
            image: Mat::default(),
            index: 3,
            truth: None,
            sim_marker: None,
        };
        assert_eq!(empty.fingerprint(), None);
        let geometry = Frame {
            sim_marker: Some((1.0, 2.0)),
            ..empty.clone()
        };
        let moved = Frame {
            sim_marker: Some((1.0, 2.000001)),
            ..empty
        };
        assert!(geometry.fingerprint().is_some());
        assert_ne!(geometry.fingerprint(), moved.fingerprint());
    }
}
