//! Tracked intensity+gradient: what the runtime calls at loop rate.
//!
//! Between two frames the spot moves a few pixels, so searching a window of
//! `track_window_px` around the last position costs a few percent of a full
//! frame. When the marker is not in the window it is searched again in a
//! window twice as large, then in the whole frame; when the whole frame has
//! no marker the track is dropped and the next frame is searched in full.
//! Inside the windows the score floor may be laxer than in the whole frame
//! (`detector.track_score_min`): strict to acquire, lax to keep.

use anyhow::Result;
use opencv::core::{Mat, Rect};
use opencv::prelude::*;

use super::frame::to_bgr8;
use super::{Detector, IntensityGradient, Marker};
use crate::config::DetectorConfig;

/// Where the last successful (or final) search looked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    /// A window around the previous marker (full-frame pixels).
    Window(Rect),
    /// The whole frame.
    Full,
}

/// The tracked detector; see the module documentation.
pub struct Tracked {
    inner: IntensityGradient,
    half_window: i32,
    /// The score floor inside a window around the track.
    window_floor: f64,
    last: Option<(f64, f64)>,
    scope: Scope,
}

impl Tracked {
    pub fn new(c: &DetectorConfig) -> Self {
        Self {
            inner: IntensityGradient::new(c),
            half_window: c.track_window_px as i32,
            window_floor: c.track_score_min.min(c.spot_score_min),
            last: None,
            scope: Scope::Full,
        }
    }

    /// The search region used for the last frame (for overlays, telemetry).
    pub fn last_scope(&self) -> Scope {
        self.scope
    }

    /// The position being tracked, if any.
    pub fn last_position(&self) -> Option<(f64, f64)> {
        self.last
    }
}

impl Detector for Tracked {
    fn detect(&mut self, frame: &Mat) -> Result<Option<Marker>> {
        let Some(bgr) = to_bgr8(frame)? else {
            self.last = None;
            return Ok(None);
        };
        let full = Rect::new(0, 0, bgr.cols(), bgr.rows());
        if let Some((u, v)) = self.last {
            for half in [self.half_window, 2 * self.half_window] {
                let window = Rect::new(
                    u.round() as i32 - half,
                    v.round() as i32 - half,
                    2 * half + 1,
                    2 * half + 1,
                ) & full;
                if let Some(m) = self
                    .inner
                    .detect_in_with_floor(&bgr, window, self.window_floor)?
                {
                    self.last = Some((m.u, m.v));
                    self.scope = Scope::Window(window);
                    return Ok(Some(m));
                }
            }
        }
        let found = self.inner.detect_in(&bgr, full)?;
        self.scope = Scope::Full;
        self.last = found.as_ref().map(|m| (m.u, m.v));
        Ok(found)
    }

    fn name(&self) -> &'static str {
        "intensity-gradient-tracked"
    }

    fn reset(&mut self) {
        self.last = None;
        self.scope = Scope::Full;
    }

    fn abstention(&self) -> Option<&str> {
        self.inner.abstention()
    }
}
