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
}

/// Turns OpenCV's own logging off (process-wide, idempotent, cheap). Called
/// by every [`OpenCvCamera`] constructor and by the commands that read
/// images, before OpenCV is first used.
pub fn silence_opencv_logs() {
    // Only fails if OpenCV rejects the level, which it does not for SILENT;
    // logging would then merely stay on.
    let _ = opencv::core::set_log_level(opencv::core::LogLevel::LOG_LEVEL_SILENT);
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

/// OpenCV `VideoCapture` over a device index or a video file.
pub struct OpenCvCamera {
    capture: VideoCapture,
    name: String,
    index: u64,
}

impl OpenCvCamera {
    pub fn open_device(index: i32, width: u32, height: u32) -> Result<Self, CameraError> {
        silence_opencv_logs();
        let err = |e: opencv::Error| CameraError::Device(format!("device {index}: {}", e.message));
        let mut capture = VideoCapture::new(index, videoio::CAP_ANY).map_err(err)?;
        if !capture.is_opened().map_err(err)? {
            return Err(CameraError::Device(format!(
                "device {index} could not be opened"
            )));
        }
        // Best effort: a device that cannot do this resolution keeps its own.
        let _ = capture.set(videoio::CAP_PROP_FRAME_WIDTH, f64::from(width));
        let _ = capture.set(videoio::CAP_PROP_FRAME_HEIGHT, f64::from(height));
        Ok(Self {
            capture,
            name: format!("device {index}"),
            index: 0,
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
        let capture = VideoCapture::from_file(path, videoio::CAP_ANY).map_err(err)?;
        if !capture.is_opened().map_err(err)? {
            return Err(CameraError::Device(format!(
                "{shown}: not a readable video"
            )));
        }
        Ok(Self {
            capture,
            name: shown,
            index: 0,
        })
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
            return Err(CameraError::EndOfStream);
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
}
