//! The one rig factory: camera, motors and detector for a config, built the
//! same way for the console and for the tests, so the tests run the
//! production assembly.

use crate::config::{CameraSource, Config};
use crate::hw::{
    Camera, HilCamera, MockRig, Motors, OpenCvCamera, PositionTap, RigKind, TappedMotors,
    open_motors,
};
use crate::sim::RenderStyle;
use crate::vision::Detector;

use super::workers::WorkerFault;

/// The hardware (or mock) the runtime drives.
pub struct RigParts {
    pub camera: Box<dyn Camera>,
    pub motors: Box<dyn Motors>,
    /// `None` when the camera reports the marker itself (geometry only).
    pub detector: Option<Box<dyn Detector + Send>>,
    pub kind: RigKind,
    /// A failure to inject into one worker (tests, `CTRVS_FAULT`).
    pub fault: Option<WorkerFault>,
}

/// What the simulated endoscope of the mock rig delivers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimFrames {
    /// Rendered frames, searched by the configured detector (the console).
    Rendered,
    /// The projected marker without images or detection: the same loop,
    /// fast enough for many tests. Only the mock camera has it; a
    /// hardware-in-the-loop camera always renders.
    GeometryOnly,
}

impl RigParts {
    /// Builds the rig `config` describes. Motors come from `hw::open_motors`
    /// (always behind `LimitedMotors`); with the mock driver they and the
    /// simulated camera act on `rig`, so a caller holding `rig` sees the
    /// plant they drive. The simulated camera with a real driver is hardware
    /// in the loop: the simulated tube follows the real motors.
    pub fn build(config: &Config, rig: &MockRig, frames: SimFrames) -> Result<RigParts, String> {
        let motors = open_motors(config, Some(rig)).map_err(|e| format!("{e:#}"))?;
        let kind = match (&config.camera.source, motors.is_real()) {
            (_, false) => RigKind::Mock,
            (CameraSource::Sim, true) => RigKind::HardwareInTheLoop,
            (_, true) => RigKind::Real,
        };
        let tap = PositionTap::default();
        let geometry_only = frames == SimFrames::GeometryOnly
            && kind == RigKind::Mock
            && config.camera.source == CameraSource::Sim;
        let camera: Box<dyn Camera> = match &config.camera.source {
            CameraSource::Sim if kind == RigKind::HardwareInTheLoop => {
                Box::new(HilCamera::new(config, tap.clone())?)
            }
            CameraSource::Sim if geometry_only => Box::new(rig.geometry_camera(config)),
            CameraSource::Sim => Box::new(rig.camera(config, RenderStyle::default())?),
            CameraSource::Device(i) => Box::new(
                OpenCvCamera::open_device(*i, config.camera.width, config.camera.height)
                    .map_err(|e| e.to_string())?,
            ),
            CameraSource::File(p) => {
                Box::new(OpenCvCamera::open_file(p).map_err(|e| e.to_string())?)
            }
            CameraSource::Stream(url) => {
                Box::new(OpenCvCamera::open_stream(url).map_err(|e| e.to_string())?)
            }
        };
        let motors: Box<dyn Motors> = if kind == RigKind::HardwareInTheLoop {
            Box::new(TappedMotors::new(motors, tap))
        } else {
            motors
        };
        let detector =
            (!geometry_only).then(|| crate::vision::detector_from_config(&config.detector));
        Ok(RigParts {
            camera,
            motors,
            detector,
            kind,
            fault: None,
        })
    }
}
