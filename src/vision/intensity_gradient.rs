//! The paper's adopted detector (Sec. III.B, Fig. 2): intensity and gradient.
//!
//! The paper's steps:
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
//! other tissue (issue 10; docs/vision.md has the figures):
//! - *Candidates relative to the tissue, on a half-size image.* P is
//!   computed on the frame halved (2 x 2 means); every local maximum of P
//!   standing `spot_contrast` above a wide local mean is a candidate
//!   ([`super::spot`]). Half size: a quarter of the pixels, and the smallest
//!   spots (2 px) are still a peak.
//! - *A spot score instead of the largest mean gradient alone.* On real
//!   photographs hundreds of places are bright peaks; the paper's mean
//!   gradient favours sharp texture and highlights over a soft laser spot.
//!   Each candidate is scored in two stages ([`super::spot`]: a logistic
//!   model, then a boosted forest, [`super::boost`]) on physical features:
//!   contrast, size, roundness, the glow of the halo, the share of red in
//!   the light added around the core relative to the tissue (in linear
//!   light), red saturation, contrast against the tissue's texture, and the
//!   paper's mean gradient as one term. Both were fitted on the tune
//!   photographs of our real-photograph corpus only.
//! - *The paper's region, at a level relative to the spot.* The winner's
//!   region is the paper's binary image of P (opening, closing, outer
//!   contour) at full resolution, at a level `LOCAL_LEVEL` of the way from
//!   the tissue to the spot's peak (its core: a nearby highlight or bright
//!   tissue does not merge with it), centroid by moments.
//! - *Abstain rather than guess.* A best candidate below `spot_score_min`
//!   (probability) gives no marker; when its log-odds are less than
//!   `abstain_log_odds` above the log of the summed odds of the candidates
//!   far from it (given that one of them is the spot, the best is it with
//!   less than sigmoid of that margin), no marker is reported and
//!   [`Detector::abstention`] says why: for servoing a wrong position is
//!   worse than "marker lost".
//! - *Optional colour gate* (`halo_red_gain`, `halo_red_dominance`, both 0
//!   by default): the winner's halo must be redder than the tissue (see
//!   [`red_halo`]); the score already weighs colour, softly.

use anyhow::Result;
use opencv::core::{Mat, Point, Rect};
use opencv::prelude::*;

use super::candidates::{self, Region, Weights, grey, grow};
use super::field_of_view::FieldOfView;
use super::frame::to_bgr8;
use super::spot::{self, Candidate, SpotSearch};
use super::{Detector, Marker};
use crate::config::DetectorConfig;

/// The winner's region at full resolution: P above this fraction of the way
/// from the tissue to the spot's peak (0.5 merges a nearby highlight or
/// bright tissue into the region; 0.85 is the core; chosen on tune).
pub const LOCAL_LEVEL: f64 = 0.85;

/// Constants of the intensity+gradient detector, copied from the config.
#[derive(Debug, Clone)]
struct Params {
    weights: Weights,
    spot_contrast: i16,
    gradient_threshold: i32,
    morph_kernel_px: u32,
    min_area_px: f64,
    halo_red_gain: f64,
    halo_red_dominance: f64,
    spot_score_min: f64,
    abstain_log_odds: f64,
}

/// Intensity + gradient detector over the whole frame (or a given window).
pub struct IntensityGradient {
    params: Params,
    kernel: Option<Mat>,
    point: Option<Mat>,
    search: SpotSearch,
    abstention: Option<String>,
}

/// A scored candidate with its probability of being the spot.
#[derive(Debug, Clone)]
pub struct Scored {
    pub candidate: Candidate,
    pub probability: f64,
}

impl IntensityGradient {
    pub fn new(c: &DetectorConfig) -> Self {
        Self {
            params: Params {
                weights: Weights::new(c.lambda, c.mu, c.intensity_threshold),
                spot_contrast: c.spot_contrast.round().clamp(1.0, 255.0) as i16,
                gradient_threshold: c.gradient_threshold.round() as i32,
                morph_kernel_px: c.morph_kernel_px,
                min_area_px: c.min_area_px,
                halo_red_gain: c.halo_red_gain,
                halo_red_dominance: c.halo_red_dominance,
                spot_score_min: c.spot_score_min,
                abstain_log_odds: c.abstain_log_odds,
            },
            kernel: None,
            point: None,
            search: SpotSearch::with_field_of_view(FieldOfView::from_config(&c.field_of_view_px)),
            abstention: None,
        }
    }

    /// Every stage-2 candidate whose peak lies inside `roi` of a continuous
    /// 8-bit BGR frame, best first (for the detector and for fitting the
    /// models: `models` overrides the built-in ones).
    pub fn candidates(
        &mut self,
        bgr: &Mat,
        roi: Rect,
        models: Option<&spot::Models>,
    ) -> Result<Vec<Scored>> {
        let (width, height) = (bgr.cols(), bgr.rows());
        let roi = roi & Rect::new(0, 0, width, height);
        if roi.width <= 0 || roi.height <= 0 {
            return Ok(Vec::new());
        }
        let crop = grow(roi, spot::MARGIN_PX, width, height);
        let p = &self.params;
        if !self.search.prepare(bgr, crop, &p.weights)? {
            return Ok(Vec::new());
        }
        let builtin = spot::Models::builtin();
        let models = models.unwrap_or(&builtin);
        let mut peaks = self.search.peaks(roi, p.spot_contrast, models.stage1);
        let order = spot::stage2_order(&mut peaks, models);
        let mut out: Vec<Scored> = Vec::new();
        // Stage 2 for the best STAGE2_KEEP peaks of stage 1 (attempts, not
        // successes: a frame of bright tissue must not cost more).
        for peak in order.iter().take(spot::STAGE2_KEEP).map(|&i| &peaks[i]) {
            let Some(c) = self
                .search
                .stage2(peak, p.gradient_threshold, models.stage2)
            else {
                continue;
            };
            // Two maxima of one region are one candidate.
            if out
                .iter()
                .any(|o| (o.candidate.u - c.u).hypot(o.candidate.v - c.v) < 2.0)
            {
                continue;
            }
            out.push(Scored {
                probability: spot::probability(c.logit),
                candidate: c,
            });
        }
        out.sort_by(|a, b| b.probability.total_cmp(&a.probability));
        Ok(out)
    }

    /// The paper's region of the candidate `c` at full resolution (module
    /// doc), or `None` when nothing of it passes.
    pub fn localise(&mut self, bgr: &Mat, c: &Candidate) -> Result<Option<Region>> {
        let (width, height) = (bgr.cols(), bgr.rows());
        let data = bgr.data_bytes()?;
        let p = &self.params;
        // Centred on the peak: the half-image region may have merged with a
        // neighbour (a highlight, bright tissue) and its centroid with it.
        let (cu, cv) = (c.peak_u.round() as i32, c.peak_v.round() as i32);
        if cu < 0 || cv < 0 || cu >= width || cv >= height {
            return Ok(None);
        }
        let centre = Rect::new(cu, cv, 1, 1);
        let near = grow(
            centre,
            ((c.radius / 2.0).ceil() as i32).max(2),
            width,
            height,
        );
        let mut peak = (0u8, Point::new(cu, cv));
        for y in near.y..near.y + near.height {
            for x in near.x..near.x + near.width {
                let i = ((y * width + x) * 3) as usize;
                let v = p.weights.level(&data[i..i + 3]);
                if v > peak.0 {
                    peak = (v, Point::new(x, y));
                }
            }
        }
        let level = c.tissue + LOCAL_LEVEL * (f64::from(peak.0) - c.tissue);
        let weights = p.weights.with_threshold(level.min(f64::from(peak.0)));
        let window = grow(
            centre,
            ((2.0 * c.radius + 8.0).ceil() as i32).min(48),
            width,
            height,
        );
        let kernel = match &self.kernel {
            Some(k) => k,
            None => self.kernel.insert(candidates::kernel(p.morph_kernel_px)?),
        };
        let pick = |regions: Vec<Region>| -> Option<Region> {
            regions
                .into_iter()
                .filter(|r| {
                    r.rect.contains(peak.1)
                        || (r.u - c.peak_u).hypot(r.v - c.peak_v) <= c.radius + 3.0
                })
                .min_by(|a, b| {
                    let d =
                        |r: &Region| (r.u - f64::from(peak.1.x)).hypot(r.v - f64::from(peak.1.y));
                    d(a).total_cmp(&d(b))
                })
        };
        let mask =
            candidates::window_regions(data, width, window, &weights, kernel, p.min_area_px)?;
        if let Some(r) = pick(mask.regions) {
            return Ok(Some(r));
        }
        // A core smaller than the kernel: the raw binary image.
        let point = match &self.point {
            Some(k) => k,
            None => self.point.insert(candidates::kernel(1)?),
        };
        let mask = candidates::window_regions(data, width, window, &weights, point, 1.0)?;
        Ok(pick(mask.regions))
    }

    /// Detects the marker whose peak lies inside `roi` of a continuous
    /// 8-bit BGR frame (see [`to_bgr8`]).
    pub fn detect_in(&mut self, bgr: &Mat, roi: Rect) -> Result<Option<Marker>> {
        let floor = self.params.spot_score_min;
        self.detect_in_with_floor(bgr, roi, floor)
    }

    /// [`Self::detect_in`] with the score floor `floor` in place of
    /// `spot_score_min` (the tracked mode's window, see
    /// `detector.track_score_min`).
    pub fn detect_in_with_floor(
        &mut self,
        bgr: &Mat,
        roi: Rect,
        floor: f64,
    ) -> Result<Option<Marker>> {
        self.abstention = None;
        let found = self.candidates(bgr, roi, None)?;
        let p = self.params.clone();
        let mut found = found.into_iter();
        let Some(best) = found.next() else {
            return Ok(None);
        };
        if best.probability < floor {
            return Ok(None);
        }
        let bc = &best.candidate;
        // The rivals: candidates apart from the best (strongest first).
        let rivals: Vec<Scored> = found
            .filter(|o| {
                let oc = &o.candidate;
                (oc.u - bc.u).hypot(oc.v - bc.v) > bc.radius + oc.radius + 5.0
            })
            .collect();
        let rival_logits: Vec<f64> = rivals.iter().map(|o| o.candidate.logit).collect();
        if let Some(r) = rivals.first()
            && too_close_to_choose(bc.logit, &rival_logits, p.abstain_log_odds)
        {
            let others = match rivals.len() - 1 {
                0 => String::new(),
                1 => ", and 1 other".into(),
                n => format!(", and {n} others"),
            };
            self.abstention = Some(format!(
                "two candidates score alike: ({:.0}, {:.0}) {:.3} and ({:.0}, {:.0}) {:.3}{others} \
                 (log-odds {:.2} and {:.2})",
                bc.u,
                bc.v,
                best.probability,
                r.candidate.u,
                r.candidate.v,
                r.probability,
                bc.logit,
                r.candidate.logit
            ));
            return Ok(None);
        }
        let Some(region) = self.localise(bgr, bc)? else {
            return Ok(None);
        };
        let (width, height) = (bgr.cols(), bgr.rows());
        let data = bgr.data_bytes()?;
        let around = grow(region.rect, (bc.radius.ceil() as i32).max(4), width, height);
        if !red_halo(data, width, height, region.rect, around, &p) {
            return Ok(None);
        }
        Ok(Some(Marker {
            u: region.u,
            v: region.v,
            area: region.area,
            bbox: region.rect,
            contour: region.contour,
            score: best.probability,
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

/// Whether the best candidate and its rivals (the candidates apart from
/// it) score too close to choose. Given that one of them is the spot, the
/// best is it with probability odds_best / (odds_best + sum of the rivals'
/// odds), i.e. sigmoid(best - log sum exp(rivals)) in log-odds, so the rule
/// abstains when that difference is below `margin` (0 = never). With one
/// rival it is the difference of the two log-odds. A margin on the
/// probabilities themselves would abstain on 0.9999 against 0.94, a clear
/// choice.
fn too_close_to_choose(best_logit: f64, rival_logits: &[f64], margin: f64) -> bool {
    let Some(top) = rival_logits.iter().copied().reduce(f64::max) else {
        return false;
    };
    if margin <= 0.0 {
        return false;
    }
    // log sum exp, shifted by the largest term so that exp cannot overflow.
    let log_sum = top
        + rival_logits
            .iter()
            .map(|l| (l - top).exp())
            .sum::<f64>()
            .ln();
    best_logit - log_sum < margin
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

/// Mean of the thresholded gradient image (0 or 255, Eq. 3) over `rect`,
/// read on a grid of `step` pixels (1 = every pixel, the paper's mean).
pub(crate) fn mean_gradient(
    data: &[u8],
    width: i32,
    height: i32,
    rect: Rect,
    threshold: i32,
    step: usize,
) -> f64 {
    let at = |x: i32, y: i32| -> i32 {
        let (x, y) = (x.clamp(0, width - 1), y.clamp(0, height - 1));
        let i = ((y * width + x) * 3) as usize;
        grey(&data[i..i + 3])
    };
    let (mut on, mut n) = (0u32, 0u32);
    for y in (rect.y..rect.y + rect.height).step_by(step.max(1)) {
        for x in (rect.x..rect.x + rect.width).step_by(step.max(1)) {
            let (a, b, c) = (at(x - 1, y - 1), at(x, y - 1), at(x + 1, y - 1));
            let (d, f) = (at(x - 1, y), at(x + 1, y));
            let (g, h, i) = (at(x - 1, y + 1), at(x, y + 1), at(x + 1, y + 1));
            let gx = (c + 2 * f + i) - (a + 2 * d + g);
            let gy = (g + 2 * h + i) - (a + 2 * b + c);
            let grad = (gx.abs().min(255) + gy.abs().min(255)) / 2;
            n += 1;
            if grad >= threshold {
                on += 1;
            }
        }
    }
    255.0 * f64::from(on) / f64::from(n.max(1))
}

#[cfg(test)]
mod tests {
    use super::too_close_to_choose as close;

    fn logit(p: f64) -> f64 {
        (p / (1.0 - p)).ln()
    }

    #[test]
    fn candidates_are_too_close_to_choose_by_their_log_odds() {
        // Probabilities near 1 that a fraction of the best would call
        // alike are far apart in log-odds: a clear choice.
        assert!(!close(logit(0.9999), &[logit(0.94)], 1.0));
        // Alike, and equal, candidates are not.
        assert!(close(logit(0.6), &[logit(0.5)], 1.0));
        assert!(close(2.0, &[2.0], 1.0));
        // Just past the margin the best is chosen; a margin of 0 never
        // abstains, and neither does a best without rivals.
        assert!(!close(3.1, &[2.0], 1.0));
        assert!(!close(2.0, &[2.0], 0.0));
        assert!(!close(-3.0, &[], 1.0));
    }

    #[test]
    fn several_rivals_together_can_make_the_choice_too_close() {
        // Each rival alone is 1.2 behind, a clear choice; three of them
        // hold three times the odds (log 3 = 1.1), leaving the best 0.1
        // ahead of them together: given that one of the four is the spot,
        // the best is it with 52 %.
        assert!(!close(3.2, &[2.0], 1.0));
        assert!(close(3.2, &[2.0, 2.0, 2.0], 1.0));
        // Far-behind rivals add almost nothing.
        assert!(!close(3.2, &[2.0, -5.0, -5.0], 1.0));
    }
}
