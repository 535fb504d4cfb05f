//! The paper's adopted detector (Sec. III.B, Fig. 2): intensity and gradient.
//!
//! 1. P = lambda*I + mu*R, thresholded;
//! 2. opening then closing with a square kernel; outer contours;
//! 3. G = 1/2 |Gx| + 1/2 |Gy| (Eq. 3, 3x3 Sobel on the grey image, each
//!    derivative saturated to 255 as OpenCV's `convertScaleAbs`), set to 0 or
//!    255 at `gradient_threshold`;
//! 4. for each contour, the mean of G in its bounding rectangle; the contour
//!    with the largest mean is the marker; centroid by moments (Eqs. 1-2).
//!
//! Where we go beyond the paper, because its fixed levels were fitted to one
//! look (its cadaver frames; ours to our renderer) and fail on real frames of
//! other tissue (issue 10):
//! - *Threshold relative to the tissue.* A blob of P is a candidate when its
//!   peak stands `spot_contrast` above the mean P of the tissue around it
//!   ([`LocalSearch`]); its region is P above half-way between that
//!   background and the peak (capped at `intensity_threshold`, the paper's
//!   fixed level), i.e. the spot's upper half, whatever the exposure.
//! - *Colour relative to the tissue.* The laser adds red light. In linear
//!   light (gamma 2.2 undone: light adds there), the mean colour of a band
//!   around the region (the halo) is compared with the median colour of a
//!   band around the whole blob (the tissue): the halo's redness
//!   R / max(G, B) must exceed the tissue's by `halo_red_gain` (shading
//!   scales all channels and keeps redness; a white highlight lowers it),
//!   and of the halo's gain over the tissue at least `halo_red_dominance`
//!   must be red gain beyond the green and blue gains. Nothing here is an
//!   absolute colour: a faint pink halo on pale tissue passes as a deep-red
//!   one on dark tissue does.
//! - *Abstain rather than guess.* When the two best candidates far apart
//!   score within `abstain_margin` of each other, no marker is reported and
//!   [`Detector::abstention`] says why: for servoing a wrong
//!   position is worse than "marker lost".
//!
//! For speed steps 1-4 run at full resolution in a window around each blob
//! (see [`super::candidates`]).

use anyhow::Result;
use opencv::core::{Mat, Rect};
use opencv::prelude::*;

use super::candidates::{self, LocalSearch, Region, Weights, grey, grow};
use super::frame::to_bgr8;
use super::{Detector, Marker};
use crate::config::DetectorConfig;

/// Constants of the intensity+gradient detector, copied from the config.
#[derive(Debug, Clone)]
struct Params {
    weights: Weights,
    intensity_cap: f64,
    spot_contrast: u8,
    gradient_threshold: i32,
    morph_kernel_px: u32,
    min_area_px: f64,
    halo_red_gain: f64,
    halo_red_dominance: f64,
    abstain_margin: f64,
}

/// Intensity + gradient detector over the whole frame (or a given window).
pub struct IntensityGradient {
    params: Params,
    kernel: Option<Mat>,
    search: LocalSearch,
    abstention: Option<String>,
}

/// A region that passed the colour test, with its paper score.
struct Candidate {
    gradient: f64,
    region: Region,
}

impl IntensityGradient {
    pub fn new(c: &DetectorConfig) -> Self {
        Self {
            params: Params {
                weights: Weights::new(c.lambda, c.mu, c.intensity_threshold),
                intensity_cap: c.intensity_threshold,
                spot_contrast: c.spot_contrast.round().clamp(1.0, 255.0) as u8,
                gradient_threshold: c.gradient_threshold.round() as i32,
                morph_kernel_px: c.morph_kernel_px,
                min_area_px: c.min_area_px,
                halo_red_gain: c.halo_red_gain,
                halo_red_dominance: c.halo_red_dominance,
                abstain_margin: c.abstain_margin,
            },
            kernel: None,
            search: LocalSearch::default(),
            abstention: None,
        }
    }

    /// Detects the marker whose bright core starts inside `roi` of a
    /// continuous 8-bit BGR frame (see [`to_bgr8`]).
    pub fn detect_in(&mut self, bgr: &Mat, roi: Rect) -> Result<Option<Marker>> {
        self.abstention = None;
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
        let mut found: Vec<Candidate> = Vec::new();
        for blob in self
            .search
            .find(data, width, roi, &p.weights, p.spot_contrast)
        {
            // Most blobs are highlights or bright tissue: the colour test on
            // the blob's rectangle rules them out before any morphology.
            let level =
                (0.5 * (f64::from(blob.peak) + f64::from(blob.background))).min(p.intensity_cap);
            let weights = p.weights.with_threshold(level);
            let size = blob.rect.width.max(blob.rect.height);
            let window = grow(blob.rect, (size / 2).clamp(2, 10) + 4, width, height);
            let mask =
                candidates::window_regions(data, width, window, &weights, kernel, p.min_area_px)?;
            for region in mask.regions {
                if !red_halo(data, width, height, region.rect, blob.rect, p) {
                    continue;
                }
                let gradient =
                    mean_gradient(data, width, height, region.rect, p.gradient_threshold);
                found.push(Candidate { gradient, region });
            }
        }
        // The paper's rule: the largest mean gradient (ties: larger area).
        found.sort_by(|a, b| {
            b.gradient
                .total_cmp(&a.gradient)
                .then(b.region.area.total_cmp(&a.region.area))
        });
        let mut found = found.into_iter();
        let Some(best) = found.next() else {
            return Ok(None);
        };
        // Regions of one spot (a core split by noise) are not rivals.
        let reach = f64::from(best.region.rect.width.max(best.region.rect.height)) + 5.0;
        let rival =
            found.find(|c| (c.region.u - best.region.u).hypot(c.region.v - best.region.v) > reach);
        if let Some(r) = rival
            && p.abstain_margin > 0.0
            && r.gradient >= (1.0 - p.abstain_margin) * best.gradient
        {
            self.abstention = Some(format!(
                "two candidates score alike: ({:.0}, {:.0}) {:.1} and ({:.0}, {:.0}) {:.1}",
                best.region.u, best.region.v, best.gradient, r.region.u, r.region.v, r.gradient
            ));
            return Ok(None);
        }
        let (g, r) = (best.gradient, best.region);
        Ok(Some(Marker {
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

    /// Set when two candidates far apart scored too close to choose.
    fn abstention(&self) -> Option<&str> {
        self.abstention.as_deref()
    }
}

/// Whether the halo around the region `rect` is redder than the tissue
/// around its `blob` (everything that stands out of the tissue), in the
/// sense of the module doc. With both halo keys 0 every region passes (the
/// paper's rule alone).
fn red_halo(data: &[u8], width: i32, height: i32, rect: Rect, blob: Rect, p: &Params) -> bool {
    if p.halo_red_gain <= 0.0 && p.halo_red_dominance <= 0.0 {
        return true;
    }
    let size = rect.width.max(rect.height);
    let halo_out = grow(rect, (size / 3).max(2), width, height);
    let tissue_in = grow(blob | halo_out, 3, width, height);
    let blob_size = tissue_in.width.max(tissue_in.height);
    let tissue_out = grow(tissue_in, (blob_size / 4).max(4), width, height);
    let (Some(halo), Some(tissue)) = (
        band_mean_linear(data, width, halo_out, rect),
        band_median(data, width, tissue_out, tissue_in),
    ) else {
        return false;
    };
    let tissue = tissue.map(linear);
    let [db, dg, dr] = [0, 1, 2].map(|c| halo[c] - tissue[c]);
    // Redness as chromaticity: shading scales all channels and keeps it,
    // the laser's red light raises it, a white highlight lowers it.
    let redness = |c: [f64; 3]| c[2] / c[0].max(c[1]).max(1e-4);
    dr > 0.0
        && redness(halo) >= (1.0 + p.halo_red_gain) * redness(tissue)
        && dr - dg.max(db) >= p.halo_red_dominance * dr
}

/// An 8-bit sRGB-like level in linear light (gamma 2.2), 0..1: light adds
/// linearly, so the laser's red gain and a highlight's white gain are
/// compared there, not in the camera's gamma-encoded levels.
fn linear(level: u8) -> f64 {
    LINEAR[usize::from(level)]
}

/// [`linear`] of every level (a table: the colour test reads many pixels).
static LINEAR: std::sync::LazyLock<[f64; 256]> =
    std::sync::LazyLock::new(|| std::array::from_fn(|i| (i as f64 / 255.0).powf(2.2)));

/// Per-channel mean (B, G, R) in linear light of the pixels in `outer` but
/// not in `inner`; `None` when there are none.
fn band_mean_linear(data: &[u8], width: i32, outer: Rect, inner: Rect) -> Option<[f64; 3]> {
    let (mut sum, mut n) = ([0.0; 3], 0u32);
    for y in outer.y..outer.y + outer.height {
        let row = &data[((y * width + outer.x) * 3) as usize..][..(outer.width * 3) as usize];
        for (k, px) in row.chunks_exact(3).enumerate() {
            if inner.contains(opencv::core::Point::new(outer.x + k as i32, y)) {
                continue;
            }
            n += 1;
            for c in 0..3 {
                sum[c] += LINEAR[usize::from(px[c])];
            }
        }
    }
    (n > 0).then(|| sum.map(|s| s / f64::from(n)))
}

/// Per-channel medians (B, G, R) of the pixels in `outer` but not in
/// `inner`, sampled on a grid coarse enough for about 256 samples; `None`
/// when the band is empty (e.g. cut away by the frame edge).
fn band_median(data: &[u8], width: i32, outer: Rect, inner: Rect) -> Option<[u8; 3]> {
    let area = i64::from(outer.width) * i64::from(outer.height)
        - i64::from(inner.width) * i64::from(inner.height);
    let step = ((area.max(1) as f64 / 256.0).sqrt().floor() as i32).max(1);
    let mut channels: [Vec<u8>; 3] = Default::default();
    for y in (outer.y..outer.y + outer.height).step_by(step as usize) {
        for x in (outer.x..outer.x + outer.width).step_by(step as usize) {
            if inner.contains(opencv::core::Point::new(x, y)) {
                continue;
            }
            let i = ((y * width + x) * 3) as usize;
            for (c, values) in channels.iter_mut().enumerate() {
                values.push(data[i + c]);
            }
        }
    }
    if channels[0].is_empty() {
        return None;
    }
    Some(channels.map(|mut v| {
        let mid = v.len() / 2;
        *v.select_nth_unstable(mid).1
    }))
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
