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
/// A thumbnail pixel is shown anew only when one of its channels has moved
/// this many levels from what is shown (3 % of full scale).
const STEADY_LEVELS: u8 = 8;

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
                self.thumbnail.send_modify(|shown| match shown {
                    Some(shown) => hold_steady(shown, &t),
                    None => *shown = Some(t),
                });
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

/// Downsamples a BGR8 frame to an RGB thumbnail by area averaging: each
/// thumbnail pixel is the mean of the frame pixels it covers (6 x 6 of a
/// 720 x 576 frame). A nearest-neighbour pick showed each pixel's own
/// sensor noise, so every cell of the camera panel changed with every frame
/// and the console sent 140 KB/s (256 colours) to 500 KB/s (24-bit) at
/// 100x30 over SSH; and a spot smaller than the stride could fall between
/// two samples and vanish from the view.
pub fn thumbnail(image: &opencv::core::Mat) -> Option<Thumbnail> {
    let (w, h) = (image.cols() as usize, image.rows() as usize);
    if w == 0 || h == 0 || image.typ() != opencv::core::CV_8UC3 {
        return None;
    }
    let tw = THUMB_W.min(w);
    let th = (h * tw / w).max(1);
    let mut small = opencv::core::Mat::default();
    opencv::imgproc::resize(
        image,
        &mut small,
        opencv::core::Size::new(tw as i32, th as i32),
        0.0,
        0.0,
        opencv::imgproc::INTER_AREA,
    )
    .ok()?;
    let rgb = small
        .data_bytes()
        .ok()?
        .chunks_exact(3)
        .flat_map(|px| [px[2], px[1], px[0]])
        .collect();
    Some(Thumbnail {
        width: tw,
        height: th,
        rgb,
        source_size: (w as f64, h as f64),
    })
}

/// Updates the shown thumbnail with `new`, pixel by pixel, only where a
/// channel moved more than [`STEADY_LEVELS`] from what is shown: a still
/// scene then leaves the camera panel as it is, and the console sends the
/// terminal nothing for it. In 24-bit colour every level of sensor noise
/// left after averaging changed a cell (390 KB/s at 100x30). What moves
/// shows within a frame; a slow drift shows once it adds up to the step.
pub fn hold_steady(shown: &mut Thumbnail, new: &Thumbnail) {
    if (shown.width, shown.height) != (new.width, new.height) || shown.rgb.len() != new.rgb.len() {
        *shown = new.clone();
        return;
    }
    shown.source_size = new.source_size;
    for (old, px) in shown.rgb.chunks_exact_mut(3).zip(new.rgb.chunks_exact(3)) {
        if old
            .iter()
            .zip(px)
            .any(|(a, b)| a.abs_diff(*b) > STEADY_LEVELS)
        {
            old.copy_from_slice(px);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{CV_8UC3, Mat, Scalar};
    use rand::{Rng, SeedableRng};

    /// A 720 x 576 tissue-coloured frame with a white 5 x 5 px spot at
    /// (`x`, `y`) and uniform sensor noise of +-`noise` levels, seeded.
    fn frame(x: i32, y: i32, noise: i32, seed: u64) -> Mat {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut img = Mat::new_rows_cols_with_default(576, 720, CV_8UC3, Scalar::all(0.0))
            .unwrap_or_else(|e| panic!("{e}"));
        let data = img.data_bytes_mut().unwrap_or_else(|e| panic!("{e}"));
        for (i, px) in data.chunks_exact_mut(3).enumerate() {
            let (px_x, px_y) = ((i % 720) as i32, (i / 720) as i32);
            let spot = (x..x + 5).contains(&px_x) && (y..y + 5).contains(&px_y);
            for (c, base) in [90, 100, 170].into_iter().enumerate() {
                let level = if spot {
                    255
                } else {
                    base + rng.random_range(-noise..=noise)
                };
                px[c] = level.clamp(0, 255) as u8;
            }
        }
        img
    }

    fn rgb_at(t: &Thumbnail, x: usize, y: usize) -> [u8; 3] {
        let i = (y * t.width + x) * 3;
        [t.rgb[i], t.rgb[i + 1], t.rgb[i + 2]]
    }

    /// The frame's 5 x 5 spot at (1, 1) lies between the samples of a
    /// nearest-neighbour thumbnail (every 6th pixel from 0): averaged, it
    /// lifts its thumbnail pixel well above the tissue.
    #[test]
    fn a_spot_between_the_samples_shows_in_the_thumbnail() {
        let t = thumbnail(&frame(1, 1, 0, 1)).unwrap_or_else(|| panic!("thumbnail"));
        assert_eq!((t.width, t.height), (120, 96));
        let [r, g, b] = rgb_at(&t, 0, 0);
        assert!(r > 150 && g > 150, "{:?}", [r, g, b]);
        assert_eq!(
            rgb_at(&t, 1, 0),
            [170, 100, 90],
            "the tissue beside it, RGB"
        );
    }

    /// Two frames of the same still scene with fresh noise leave the shown
    /// thumbnail as it was (so the console redraws no camera cell); the
    /// spot moved 60 px shows at once, where it left and where it went.
    #[test]
    fn a_still_scene_leaves_the_shown_thumbnail_as_it_is() {
        let first = thumbnail(&frame(300, 240, 8, 1)).unwrap_or_else(|| panic!("first"));
        let mut shown = first.clone();
        hold_steady(
            &mut shown,
            &thumbnail(&frame(300, 240, 8, 2)).unwrap_or_else(|| panic!("second")),
        );
        assert_eq!(shown, first);
        hold_steady(
            &mut shown,
            &thumbnail(&frame(360, 240, 8, 3)).unwrap_or_else(|| panic!("moved")),
        );
        assert!(rgb_at(&shown, 60, 40)[1] > 110, "spot shown where it went");
        assert!(rgb_at(&shown, 50, 40)[1] < 110, "and gone where it was");
    }

    #[test]
    fn a_new_size_replaces_the_shown_thumbnail() {
        let mut shown = Thumbnail {
            width: 1,
            height: 1,
            rgb: vec![0, 0, 0],
            source_size: (1.0, 1.0),
        };
        let new = thumbnail(&frame(0, 0, 0, 1)).unwrap_or_else(|| panic!("thumbnail"));
        hold_steady(&mut shown, &new);
        assert_eq!(shown, new);
    }
}
