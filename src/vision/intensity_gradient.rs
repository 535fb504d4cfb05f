//! The paper's adopted detector (Sec. III.B, Fig. 2): intensity and gradient.
//!
//! 1. P = lambda*I + mu*R, thresholded (a fixed grey level from config: the
//!    laser core saturates, so a fixed level is robust where an adaptive one,
//!    e.g. Otsu, would split the tissue when no spot is in view);
//! 2. opening then closing with a square kernel; outer contours;
//! 3. G = 1/2 |Gx| + 1/2 |Gy| (Eq. 3, 3x3 Sobel on the grey image, each
//!    derivative saturated to 255 as OpenCV's `convertScaleAbs`), set to 0 or
//!    255 at `gradient_threshold`;
//! 4. for each contour, the mean of G in its bounding rectangle; the contour
//!    with the largest mean is the marker; centroid by moments (Eqs. 1-2).
//!
//! Our addition, because the paper never says how a frame *without* a marker
//! is recognised and specular highlights are as bright and as sharp as the
//! spot: a contour is a candidate only if enough of the ring around it is
//! laser-red (red saturated, green and blue low), see
//! `detector.halo_min_fraction`. Set it to 0 for the paper's criterion alone.
//!
//! For speed the threshold of P runs first on a coarse grid and steps 1-4 run
//! at full resolution in a window around each bright blob (see
//! [`super::candidates`]); the result equals running them on the full frame
//! except for blobs closer than a window's padding to each other.

use anyhow::Result;
use opencv::core::{Mat, Rect};
use opencv::prelude::*;

use super::candidates::{self, CoarseSearch, Region, Weights, grey, grow};
use super::frame::to_bgr8;
use super::{Detector, Marker};
use crate::config::DetectorConfig;

/// Constants of the intensity+gradient detector, copied from the config.
#[derive(Debug, Clone)]
struct Params {
    weights: Weights,
    gradient_threshold: i32,
    morph_kernel_px: u32,
    min_area_px: f64,
    red_min: i32,
    red_excess: i32,
    halo_min_fraction: f64,
}

/// Intensity + gradient detector over the whole frame (or a given window).
pub struct IntensityGradient {
    params: Params,
    kernel: Option<Mat>,
    coarse: CoarseSearch,
}

impl IntensityGradient {
    pub fn new(c: &DetectorConfig) -> Self {
        Self {
            params: Params {
                weights: Weights::new(c.lambda, c.mu, c.intensity_threshold),
                gradient_threshold: c.gradient_threshold.round() as i32,
                morph_kernel_px: c.morph_kernel_px,
                min_area_px: c.min_area_px,
                red_min: c.marker_red_min.round() as i32,
                red_excess: c.marker_red_excess.round() as i32,
                halo_min_fraction: c.halo_min_fraction,
            },
            kernel: None,
            coarse: CoarseSearch::default(),
        }
    }

    /// Detects the marker whose bright core starts inside `roi` of a
    /// continuous 8-bit BGR frame (see [`to_bgr8`]).
    pub fn detect_in(&mut self, bgr: &Mat, roi: Rect) -> Result<Option<Marker>> {
        let (width, height) = (bgr.cols(), bgr.rows());
        let roi = roi & Rect::new(0, 0, width, height);
        if roi.width <= 0 || roi.height <= 0 {
            return Ok(None);
        }
        let kernel = match &self.kernel {
            Some(k) => k,
            None => self
                .kernel
                .insert(candidates::kernel(self.params.morph_kernel_px)?),
        };
        let data = bgr.data_bytes()?;
        let p = &self.params;
        let mut best: Option<(f64, Region)> = None;
        for blob in self.coarse.find(data, width, roi, &p.weights) {
            let size = blob.rect.width.max(blob.rect.height);
            let window = grow(blob.rect, ring_width(size) + 4, width, height);
            // A white highlight has no laser-red pixel anywhere near it: skip
            // the morphology and contours (most blobs in a frame are these).
            if p.halo_min_fraction > 0.0 && !any_laser_red(data, width, window, p) {
                continue;
            }
            let found =
                candidates::window_regions(data, width, window, &p.weights, kernel, p.min_area_px)?;
            for region in found.regions {
                if halo_fraction(data, width, height, region.rect, p) < p.halo_min_fraction {
                    continue;
                }
                let g = mean_gradient(data, width, height, region.rect, p.gradient_threshold);
                let better = match &best {
                    None => true,
                    Some((bg, br)) => g > *bg || (g == *bg && region.area > br.area),
                };
                if better {
                    best = Some((g, region));
                }
            }
        }
        Ok(best.map(|(g, r)| Marker {
            u: r.u,
            v: r.v,
            area: r.area,
            bbox: r.rect,
            contour: r.contour,
            score: g,
        }))
    }
}

impl Detector for IntensityGradient {
    fn detect(&mut self, frame: &Mat) -> Result<Option<Marker>> {
        let Some(bgr) = to_bgr8(frame)? else {
            return Ok(None);
        };
        let full = Rect::new(0, 0, bgr.cols(), bgr.rows());
        self.detect_in(&bgr, full)
    }

    fn name(&self) -> &'static str {
        "intensity-gradient"
    }
}

/// Width of the ring searched for the laser-red halo around a bright core
/// of the given size: the halo is about half the core's radius wide.
fn ring_width(size: i32) -> i32 {
    (size / 2).clamp(2, 10)
}

fn is_laser_red(px: &[u8], p: &Params) -> bool {
    let (b, g, r) = (i32::from(px[0]), i32::from(px[1]), i32::from(px[2]));
    r >= p.red_min && r - g.max(b) >= p.red_excess
}

/// Whether any pixel of `window` is laser-red.
fn any_laser_red(data: &[u8], width: i32, window: Rect, p: &Params) -> bool {
    (window.y..window.y + window.height).any(|y| {
        let start = ((y * width + window.x) * 3) as usize;
        data[start..start + (window.width * 3) as usize]
            .chunks_exact(3)
            .any(|px| is_laser_red(px, p))
    })
}

/// Fraction of the ring around `rect` whose pixels are laser-red.
fn halo_fraction(data: &[u8], width: i32, height: i32, rect: Rect, p: &Params) -> f64 {
    let outer = grow(rect, ring_width(rect.width.max(rect.height)), width, height);
    let (mut red, mut total) = (0u32, 0u32);
    for y in outer.y..outer.y + outer.height {
        let row = &data[(y * width * 3) as usize..][..(width * 3) as usize];
        for x in outer.x..outer.x + outer.width {
            if rect.contains(opencv::core::Point::new(x, y)) {
                continue;
            }
            total += 1;
            if is_laser_red(&row[(x * 3) as usize..][..3], p) {
                red += 1;
            }
        }
    }
    if total == 0 {
        0.0
    } else {
        f64::from(red) / f64::from(total)
    }
}

/// Mean of the thresholded gradient image (0 or 255, Eq. 3) over `rect`.
fn mean_gradient(data: &[u8], width: i32, height: i32, rect: Rect, threshold: i32) -> f64 {
    let at = |x: i32, y: i32| -> i32 {
        let (x, y) = (x.clamp(0, width - 1), y.clamp(0, height - 1));
        let i = ((y * width + x) * 3) as usize;
        grey(&data[i..i + 3])
    };
    let mut on = 0u32;
    for y in rect.y..rect.y + rect.height {
        for x in rect.x..rect.x + rect.width {
            let (a, b, c) = (at(x - 1, y - 1), at(x, y - 1), at(x + 1, y - 1));
            let (d, f) = (at(x - 1, y), at(x + 1, y));
            let (g, h, i) = (at(x - 1, y + 1), at(x, y + 1), at(x + 1, y + 1));
            let gx = (c + 2 * f + i) - (a + 2 * d + g);
            let gy = (g + 2 * h + i) - (a + 2 * b + c);
            let grad = (gx.abs().min(255) + gy.abs().min(255)) / 2;
            if grad >= threshold {
                on += 1;
            }
        }
    }
    let n = (rect.width * rect.height).max(1) as f64;
    255.0 * f64::from(on) / n
}
