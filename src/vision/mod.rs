//! Laser-marker detectors on OpenCV frames (Section III of Wu et al. 2019).
//!
//! Every detector answers `Ok(Some(marker))`, `Ok(None)` ("no marker in this
//! frame", a valid answer the servo loop must handle) or `Err` for frames it
//! cannot read (wrong depth, channel count). It never panics on odd input.
//!
//! The runtime calls [`detector_from_config`], which for the adopted method
//! (intensity + gradient) returns the [`tracked::Tracked`] detector: a small
//! search window around the last marker, grown and then dropped for the full
//! frame when the marker is not in it.

pub mod boost;
pub mod candidates;
pub mod dataset;
pub mod field_of_view;
pub mod frame;
pub mod intensity;
pub mod intensity_gradient;
pub mod overlay;
pub mod saliency;
pub mod saliency_bd;
pub mod saliency_mr;
pub mod spot;
pub mod spot_fit;
pub mod superpixels;
pub mod tracked;

use opencv::core::{Mat, Point, Rect};

use crate::config::{DetectorConfig, DetectorMethod};

pub use intensity::Intensity;
pub use intensity_gradient::IntensityGradient;
pub use saliency_bd::SaliencyBd;
pub use saliency_mr::SaliencyMr;
pub use tracked::Tracked;

/// A detected laser marker, in full-frame pixel coordinates (x right, y down,
/// pixel centres at integer coordinates, as OpenCV).
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// Sub-pixel centroid (Eq. 2), pixels.
    pub u: f64,
    pub v: f64,
    /// Area of the marker region, pixels.
    pub area: f64,
    /// Bounding rectangle of the marker contour.
    pub bbox: Rect,
    /// Outer contour of the marker region, full-frame pixels.
    pub contour: Vec<Point>,
    /// Method-specific confidence: the probability that the candidate is the
    /// spot (0..1, the learned score of `spot`) for intensity+gradient, area
    /// for intensity, mean saliency (0..1) for MR and BD.
    pub score: f64,
}

/// A marker detector. `&mut self` lets detectors keep buffers and tracking
/// state between frames.
pub trait Detector {
    /// Detects the marker in a BGR (or grey, BGRA, 16-bit) frame.
    fn detect(&mut self, frame: &Mat) -> anyhow::Result<Option<Marker>>;

    /// Short method name, as on the command line.
    fn name(&self) -> &'static str;

    /// Forgets any tracking state (e.g. after a jump in the video).
    fn reset(&mut self) {}

    /// Why the last frame gave no marker when the detector saw candidates
    /// but declined to choose (see `detector.abstain_log_odds`); `None` when
    /// it found a marker or nothing worth reporting.
    fn abstention(&self) -> Option<&str> {
        None
    }
}

/// The detector the runtime should call at loop rate for `config.method`:
/// intensity+gradient comes tracked, the others full-frame.
pub fn detector_from_config(config: &DetectorConfig) -> Box<dyn Detector + Send> {
    detector_for(config.method, config, true)
}

/// A detector for `method` with the constants of `config`; `tracked` only
/// affects intensity+gradient (the other methods have no tracked mode).
pub fn detector_for(
    method: DetectorMethod,
    config: &DetectorConfig,
    tracked: bool,
) -> Box<dyn Detector + Send> {
    match method {
        DetectorMethod::IntensityGradient if tracked => Box::new(Tracked::new(config)),
        DetectorMethod::IntensityGradient => Box::new(IntensityGradient::new(config)),
        DetectorMethod::Intensity => Box::new(Intensity::new(config)),
        DetectorMethod::Mr => Box::new(SaliencyMr::new(config)),
        DetectorMethod::Bd => Box::new(SaliencyBd::new(config)),
    }
}

/// Command-line spelling of a method.
pub fn method_name(method: DetectorMethod) -> &'static str {
    match method {
        DetectorMethod::IntensityGradient => "intensity-gradient",
        DetectorMethod::Intensity => "intensity",
        DetectorMethod::Mr => "mr",
        DetectorMethod::Bd => "bd",
    }
}

/// All four methods in the order of Table 1.
pub const ALL_METHODS: [DetectorMethod; 4] = [
    DetectorMethod::Intensity,
    DetectorMethod::Mr,
    DetectorMethod::Bd,
    DetectorMethod::IntensityGradient,
];
