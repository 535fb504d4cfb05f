//! The detect task, on its own thread: runs the marker detector on each
//! frame and publishes the latest observation and a small thumbnail for the
//! camera panel. Frames without an image (the geometry-only mock) report
//! the simulator's projected marker instead.

use std::sync::mpsc::Receiver;
use std::thread::JoinHandle;
use std::time::Instant;

use opencv::prelude::*;
use tokio::sync::watch;

use crate::hw::Frame;
use crate::servo::Pixel;
use crate::vision::Detector;

use super::telemetry::{Observation, Thumbnail};
use super::workers::Workers;

/// Thumbnail width, pixels; enough for a 120-column camera panel in half blocks.
const THUMB_W: usize = 120;

pub struct DetectTask {
    pub detector: Option<Box<dyn Detector + Send>>,
    pub frames: Receiver<(Frame, Instant)>,
    pub out: watch::Sender<Observation>,
    pub thumbnail: watch::Sender<Option<Thumbnail>>,
}

impl DetectTask {
    pub fn spawn(self, workers: &Workers) -> std::io::Result<JoinHandle<()>> {
        workers.spawn("detect", self, Self::run)
    }

    /// Runs until the capture task hangs up (at quit).
    fn run(&mut self) -> Result<(), String> {
        let mut lost = 0u32;
        while let Ok((frame, grabbed_at)) = self.frames.recv() {
            let started = Instant::now();
            let has_image = !frame.image.empty();
            let (marker, contour, error) = match (&mut self.detector, has_image) {
                (Some(d), true) => match d.detect(&frame.image) {
                    Ok(Some(m)) => (
                        Some(Pixel::new(m.u, m.v)),
                        m.contour.iter().map(|p| (p.x, p.y)).collect(),
                        None,
                    ),
                    Ok(None) => (None, Vec::new(), None),
                    Err(e) => (None, Vec::new(), Some(format!("{e:#}"))),
                },
                _ => (
                    frame.sim_marker.map(|(u, v)| Pixel::new(u, v)),
                    Vec::new(),
                    None,
                ),
            };
            let detect_ms = if has_image {
                started.elapsed().as_secs_f64() * 1e3
            } else {
                0.0
            };
            lost = if marker.is_some() {
                0
            } else {
                lost.saturating_add(1)
            };
            if has_image
                && frame.index % 2 == 0
                && let Some(t) = thumbnail(&frame.image)
            {
                self.thumbnail.send_replace(Some(t));
            }
            self.out.send_replace(Observation {
                frame: frame.index,
                grabbed_at: Some(grabbed_at),
                marker,
                contour,
                detect_ms,
                fingerprint: frame.fingerprint(),
                lost_frames: lost,
                error,
            });
        }
        Ok(())
    }
}

/// Downsamples a BGR8 frame to an RGB thumbnail (nearest neighbour: cheap,
/// and the panel resamples again anyway).
pub fn thumbnail(image: &opencv::core::Mat) -> Option<Thumbnail> {
    let (w, h) = (image.cols() as usize, image.rows() as usize);
    if w == 0 || h == 0 || image.channels() != 3 {
        return None;
    }
    let data = image.data_bytes().ok()?;
    let tw = THUMB_W.min(w);
    let th = (h * tw / w).max(1);
    let mut rgb = Vec::with_capacity(tw * th * 3);
    for y in 0..th {
        let sy = y * h / th;
        for x in 0..tw {
            let sx = x * w / tw;
            let i = (sy * w + sx) * 3;
            let px = data.get(i..i + 3)?;
            rgb.extend_from_slice(&[px[2], px[1], px[0]]);
        }
    }
    Some(Thumbnail {
        width: tw,
        height: th,
        rgb,
        source_size: (w as f64, h as f64),
    })
}
