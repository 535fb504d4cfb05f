//! Candidate spots on a half-resolution image and the learned spot score of
//! the intensity+gradient detector (issue 10, second round).
//!
//! The laser spot is light *added* to the tissue: a bright, round, smooth
//! peak of P = lambda I + mu R over its surroundings, with a halo that adds
//! mostly red light. On real photographs hundreds of other places are local
//! peaks of P (texture, edges, specular highlights), so no single absolute or
//! relative level separates the spot from them. Here:
//!
//! 1. the frame (or a window of it with a margin) is halved (means of 2 x 2
//!    pixels: a quarter of the work, and the smallest spots, 2 px, are
//!    still a peak); P is computed per pixel of the half image;
//! 2. every local maximum of P (5 x 5) whose contrast C = mean P over 3 x 3
//!    minus the background (mean P over a 72-half-pixel square of blocks,
//!    wider than the largest spot with its halo) is at least
//!    `spot_contrast` is a candidate (at most [`MAX_MAXIMA`], strongest C
//!    first);
//! 3. *stage 1*: each candidate's radial profile of P and of the colour in
//!    linear light (rings of 0-20 half pixels) gives [`STAGE1`] cheap
//!    features (contrast, half-maximum radius, glow, anisotropy, the share
//!    of red in the light added in the halo relative to the tissue ring,
//!    red saturation at the peak, ...); a logistic model scores them, and
//!    a boosted forest on the same features ranks its [`STAGE1_RERANK`]
//!    best (above [`STAGE1_FLOOR`]) again ([`stage2_order`]);
//! 4. *stage 2*: for the best [`STAGE2_KEEP`] of stage 1, the region of P
//!    above half-way between peak and tissue (the paper's binary image of
//!    P, with a relative level; grown again at three quarters of the way
//!    when it floods bright tissue or runs into a neighbour) gives
//!    [`STAGE2`] features: area, elongation, fill of its bounding box, red
//!    saturation, the halo's added light in two rings, glow, the peak's
//!    contrast against the tissue's own texture, and **the paper's mean
//!    thresholded gradient** over the region's bounding rectangle; a
//!    boosted forest of depth-4 trees ([`super::boost`]) gives the
//!    log-odds that the candidate is the spot.
//!
//! Both stages were fitted on the tune half of the real-photograph corpus
//! (`scripts/build_real_corpus.py`), never its test half, plus 3000
//! synthetic frames of seed 99 (not the evaluation's seed 1). The fit is
//! reproducible ([`super::spot_fit`] says how): it prints the stage-1
//! constants of `spot/model.rs` and writes `spot_stage1.forest` and
//! `spot_stage2.forest`. Stage-1 features are clamped to the range seen in
//! the fit and standardised, so a frame unlike the corpus cannot drive a
//! score to an extreme through one feature; the forests' leaves are
//! bounded by construction.
//!
//! This module holds the half image, its maxima and stage 1's features;
//! `spot/region.rs` grows and scores stage 2's regions; `spot/model.rs` holds the
//! fitted models and the order in which stage 2 tries the peaks.

use opencv::core::{Mat, Rect};
use opencv::imgproc;
use opencv::prelude::*;

use super::candidates::Weights;
use super::field_of_view::FieldOfView;

mod model;
mod region;

pub use model::{
    Model, Models, STAGE1_FLOOR, STAGE1_FOREST, STAGE1_MODEL, STAGE2_FOREST, fit_logistic,
    model_source, probability, rerank_shortlist, stage2_order,
};
pub use region::Candidate;

/// Local maxima of C analysed per frame, strongest first.
pub const MAX_MAXIMA: usize = 250;
/// Candidates of stage 1 passed on to stage 2.
pub const STAGE2_KEEP: usize = 6;
/// The best peaks of the logistic stage 1 that the stage-1 forest ranks
/// again (the forest is too dear for all [`MAX_MAXIMA`]).
pub const STAGE1_RERANK: usize = 40;
/// Number of stage-1 features.
pub const STAGE1: usize = 14;
/// Number of stage-2 features.
pub const STAGE2: usize = 17;

/// Stage-1 feature names, in order.
pub const STAGE1_NAMES: [&str; STAGE1] = [
    "C", "dP", "rh", "glow1", "glow2", "aniso", "red1", "red2", "sat0", "tred", "tP", "dPrel",
    "mono", "snr",
];
/// Stage-2 feature names, in order.
pub const STAGE2_NAMES: [&str; STAGE2] = [
    "s1", "dP", "r", "elong", "fill", "satR", "rr1", "rr2", "rg1", "rg2", "glow1", "glow2", "grad",
    "tred", "tP", "dPrel", "snr",
];

/// Radii of the profile rings, half-resolution pixels.
const RADII: [i32; 10] = [0, 1, 2, 3, 4, 6, 8, 11, 15, 20];
/// The background of C: mean P over blocks of BG_BLOCK x BG_BLOCK half
/// pixels, averaged over the (2 BG_BLOCKS + 1)^2 blocks around a block: a
/// 72-half-pixel (144 px) square, wider than the largest spot with its halo.
const BG_BLOCK: i32 = 8;
const BG_BLOCKS: i32 = 4;
/// A stage-2 region larger than this (half pixels, a disc of radius ~20 =
/// 40 px at full resolution: beyond the largest spot's upper half) is not
/// a spot.
const MAX_REGION_PX: f64 = 1200.0;
/// A stage-2 region more elongated than this has run into a neighbour (a
/// highlight, bright tissue) and is grown again at a higher level.
const RETRY_ELONGATION: f64 = 2.0;
/// Outer radius of the tissue ring of stage 2 at most, half pixels.
const RING_REACH: f64 = 40.0;
/// Margin added around a window so the rings and the background see tissue.
pub const MARGIN_PX: i32 = 64;
/// A channel at or above this level is clipped. A pixel whose green or blue
/// is clipped has an unknown colour (a highlight, a white core) and is left
/// out of the colour of a ring; one with only red clipped stays in: its red
/// gain is then a lower bound, so the ring's red share is, if anything,
/// underestimated.
const CLIPPED: u8 = 250;

/// One local maximum of C with its stage-1 features (half-resolution
/// coordinates of the analysed image).
#[derive(Debug, Clone)]
pub struct Peak {
    pub x: i32,
    pub y: i32,
    pub features: [f64; STAGE1],
    /// Tissue P around the peak (ring median proxy: mean of the two outer
    /// rings).
    pub tissue: f64,
    /// The logistic stage 1's log-odds (the cheap first ranking).
    pub logit: f64,
    /// The stage-1 forest's log-odds for a peak it ranked again
    /// ([`stage2_order`]); the logistic log-odds until then.
    pub rank: f64,
}

/// The half-resolution image of a window and the candidates found in it.
#[derive(Default)]
pub struct SpotSearch {
    /// The window halved (2 x 2 means), BGR, continuous, and its planes.
    half: Mat,
    planes: opencv::core::Vector<Mat>,
    /// P of `half`, and its 5 x 5 maximum.
    p: Mat,
    pmax: Mat,
    /// Background P per block of the grid (see [`BG_BLOCK`]), and the
    /// grid's size.
    bg: Vec<f32>,
    grid: (usize, usize),
    kernel5: Option<Mat>,
    /// Per half pixel, the stamp of the last flood that took it (16 bits:
    /// half the memory of 32 to keep in cache; cleared when the stamp
    /// wraps, every 65,535 floods).
    mark: Vec<u16>,
    stack: Vec<(i32, i32)>,
    stamp: u16,
    /// Floods of this frame that exceeded [`MAX_REGION_PX`]: stamp and
    /// level. A seed inside one of them, at the same or a lower level,
    /// would flood it again (textured frames offer many such seeds).
    overflowed: Vec<(u16, u8)>,
    /// The endoscope's field of view, if configured: the half image's
    /// pixels outside it take the colour of the view.
    fov: Option<FieldOfView>,
    /// Offset of the half image in the frame (full pixels) and its size.
    origin: (i32, i32),
    size: (i32, i32),
}

/// Linear light of every 8-bit level (gamma 2.2), 0..1.
static LINEAR: std::sync::LazyLock<[f32; 256]> =
    std::sync::LazyLock::new(|| std::array::from_fn(|i| (i as f32 / 255.0).powf(2.2)));

/// Ring sample offsets: 1 point at r = 0, 8 up to r = 3, 16 beyond.
static RINGS: std::sync::LazyLock<Vec<Vec<(i32, i32)>>> = std::sync::LazyLock::new(|| {
    RADII
        .iter()
        .map(|&r| {
            let n = match r {
                0 => 1,
                1..=3 => 8,
                _ => 16,
            };
            (0..n)
                .map(|k| {
                    let a = k as f64 * std::f64::consts::TAU / n as f64;
                    (
                        (f64::from(r) * a.cos()).round() as i32,
                        (f64::from(r) * a.sin()).round() as i32,
                    )
                })
                .collect()
        })
        .collect()
});

impl SpotSearch {
    /// A search that treats what lies outside `fov` (frame pixels) as no
    /// tissue; `None`: the whole frame is the view.
    pub fn with_field_of_view(fov: Option<FieldOfView>) -> Self {
        Self {
            fov,
            ..Self::default()
        }
    }

    /// Halves the `crop` of the continuous BGR frame `bgr` (means of 2 x 2
    /// pixels: the smallest spots stay a peak) and computes P, its 5 x 5
    /// maximum and the background grid of C. Returns false when the crop
    /// is too small.
    pub fn prepare(&mut self, bgr: &Mat, crop: Rect, w: &Weights) -> opencv::Result<bool> {
        let (hw, hh) = (crop.width / 2, crop.height / 2);
        if hw < 4 || hh < 4 {
            return Ok(false);
        }
        self.origin = (crop.x, crop.y);
        self.overflowed.clear();
        self.size = (hw, hh);
        if self.p.rows() != hh || self.p.cols() != hw {
            self.p = Mat::new_rows_cols_with_default(
                hh,
                hw,
                opencv::core::CV_8UC1,
                opencv::core::Scalar::all(0.0),
            )?;
        }
        // The 2 x 2 means by OpenCV's area resize (its integer-factor path
        // rounds (sum + 2) / 4, vectorised), split into planes for P.
        let window = Mat::roi(bgr, Rect::new(crop.x, crop.y, 2 * hw, 2 * hh))?;
        imgproc::resize(
            &window,
            &mut self.half,
            opencv::core::Size::new(hw, hh),
            0.0,
            0.0,
            imgproc::INTER_AREA,
        )?;
        if let Some(fov) = &self.fov {
            fov.fill_outside(self.half.data_bytes_mut()?, (hw, hh), self.origin);
        }
        opencv::core::split(&self.half, &mut self.planes)?;
        let plane = |k: usize| self.planes.get(k);
        let (b, g, r) = (plane(0)?, plane(1)?, plane(2)?);
        w.level_planes(
            b.data_bytes()?,
            g.data_bytes()?,
            r.data_bytes()?,
            self.p.data_bytes_mut()?,
        );
        let kernel = match &self.kernel5 {
            Some(k) => k,
            None => self.kernel5.insert(super::candidates::kernel(5)?),
        };
        imgproc::dilate(
            &self.p,
            &mut self.pmax,
            kernel,
            opencv::core::Point::new(-1, -1),
            1,
            opencv::core::BORDER_REPLICATE,
            opencv::core::Scalar::all(0.0),
        )?;
        // The background: mean P over blocks of BG_BLOCK x BG_BLOCK half
        // pixels, averaged over the (2 BG_BLOCKS + 1)^2 blocks around.
        let p = self.p.data_bytes()?;
        let b = BG_BLOCK as usize;
        let (uw, uh) = (hw as usize, hh as usize);
        let (gw, gh) = (uw.div_ceil(b), uh.div_ceil(b));
        // Column sums over each band of BG_BLOCK rows first (a vectorised
        // add; 8 x 255 fits a u16), then the blocks of each band.
        let mut sums = vec![0u32; gw * gh];
        let mut columns = vec![0u16; uw];
        for (gy, band) in p[..uw * uh].chunks(b * uw).enumerate() {
            columns.fill(0);
            for row in band.chunks_exact(uw) {
                for (c, &v) in columns.iter_mut().zip(row) {
                    *c += u16::from(v);
                }
            }
            for (k, chunk) in columns.chunks(b).enumerate() {
                sums[gy * gw + k] = chunk.iter().map(|&v| u32::from(v)).sum::<u32>();
            }
        }
        let mut sat = vec![0u64; (gw + 1) * (gh + 1)];
        let mut cnt = vec![0u64; (gw + 1) * (gh + 1)];
        for gy in 0..gh {
            let (mut run, mut runc) = (0u64, 0u64);
            for gx in 0..gw {
                let bw = (uw - gx * b).min(b);
                let bh = (uh - gy * b).min(b);
                run += u64::from(sums[gy * gw + gx]);
                runc += (bw * bh) as u64;
                sat[(gy + 1) * (gw + 1) + gx + 1] = sat[gy * (gw + 1) + gx + 1] + run;
                cnt[(gy + 1) * (gw + 1) + gx + 1] = cnt[gy * (gw + 1) + gx + 1] + runc;
            }
        }
        let r = BG_BLOCKS as usize;
        self.grid = (gw, gh);
        self.bg.clear();
        self.bg.extend((0..gw * gh).map(|i| {
            let (gx, gy) = (i % gw, i / gw);
            let (x0, y0) = (gx.saturating_sub(r), gy.saturating_sub(r));
            let (x1, y1) = ((gx + r + 1).min(gw), (gy + r + 1).min(gh));
            let box_sum = |t: &[u64]| {
                t[y1 * (gw + 1) + x1] + t[y0 * (gw + 1) + x0]
                    - t[y0 * (gw + 1) + x1]
                    - t[y1 * (gw + 1) + x0]
            };
            (box_sum(&sat) as f64 / box_sum(&cnt).max(1) as f64) as f32
        }));
        Ok(true)
    }

    /// Size of the half image.
    fn size(&self) -> (i32, i32) {
        self.size
    }

    /// Background P at (x, y): the block grid's value.
    fn background(&self, x: i32, y: i32) -> f64 {
        let b = BG_BLOCK;
        let (gw, _) = self.grid;
        f64::from(self.bg[(y / b) as usize * gw + (x / b) as usize])
    }

    /// Mean P over the 3 x 3 pixels around (x, y), clipped.
    fn mean3(&self, p: &[u8], x: i32, y: i32) -> f64 {
        let (hw, hh) = self.size;
        if x > 0 && y > 0 && x + 1 < hw && y + 1 < hh {
            let row = |dy: i32| {
                let i = ((y + dy) * hw + x) as usize;
                u32::from(p[i - 1]) + u32::from(p[i]) + u32::from(p[i + 1])
            };
            return f64::from(row(-1) + row(0) + row(1)) / 9.0;
        }
        let (mut s, mut n) = (0u32, 0u32);
        for ny in (y - 1).max(0)..=(y + 1).min(hh - 1) {
            for nx in (x - 1).max(0)..=(x + 1).min(hw - 1) {
                s += u32::from(p[(ny * hw + nx) as usize]);
                n += 1;
            }
        }
        f64::from(s) / f64::from(n.max(1))
    }

    /// Local maxima of P (5 x 5, plateaus counted once) whose contrast C =
    /// mean P over 3 x 3 minus the background ([`BG_BLOCK`]) is at
    /// least `contrast` and whose full-resolution position lies in `roi`,
    /// with their stage-1 features and score (at most [`MAX_MAXIMA`],
    /// strongest C first).
    pub fn peaks(&self, roi: Rect, contrast: i16, model: &Model<STAGE1>) -> Vec<Peak> {
        self.peaks_up_to(roi, contrast, model, MAX_MAXIMA)
    }

    /// [`Self::peaks`] with at most `limit` maxima instead of
    /// [`MAX_MAXIMA`]: the diagnosis of lost spots looks past the cap.
    pub fn peaks_up_to(
        &self,
        roi: Rect,
        contrast: i16,
        model: &Model<STAGE1>,
        limit: usize,
    ) -> Vec<Peak> {
        let (hw, hh) = self.size();
        let (ox, oy) = self.origin;
        let x0 = ((roi.x - ox) / 2).clamp(0, hw);
        let y0 = ((roi.y - oy) / 2).clamp(0, hh);
        let x1 = ((roi.x + roi.width - ox + 1) / 2).clamp(0, hw);
        let y1 = ((roi.y + roi.height - oy + 1) / 2).clamp(0, hh);
        let (Ok(p), Ok(pmax), Ok(half)) = (
            self.p.data_bytes(),
            self.pmax.data_bytes(),
            self.half.data_bytes(),
        ) else {
            return Vec::new();
        };
        // Per block, the level a maximum must reach (a bound: C compares
        // the 3 x 3 mean, which is at most the maximum, with the block's
        // background).
        let need: Vec<u8> = self
            .bg
            .iter()
            .map(|&b| (f64::from(b) + f64::from(contrast)).ceil().min(255.0) as u8)
            .collect();
        let (gw, _) = self.grid;
        let mut maxima: Vec<(f64, i32, i32)> = Vec::new();
        let mut need_row = vec![0u8; (x1 - x0).max(0) as usize];
        for y in y0..y1 {
            let row = (y * hw) as usize;
            let grow = (y / BG_BLOCK) as usize * gw;
            if y == y0 || y % BG_BLOCK == 0 {
                for (k, n) in need_row.iter_mut().enumerate() {
                    *n = need[grow + (x0 as usize + k) / BG_BLOCK as usize];
                }
            }
            let prow = &p[row + x0 as usize..row + x1 as usize];
            let mrow = &pmax[row + x0 as usize..row + x1 as usize];
            // Most of a row holds no maximum: test 32 pixels at a time with
            // a branch-free (vectorised) pass, and look closer only where
            // one may be.
            let width = prow.len();
            let is_max = |v: u8, m: u8, n: u8| (v >= n) & (v == m);
            let maybe = |at: usize| {
                let end = (at + 32).min(width);
                prow[at..end]
                    .iter()
                    .zip(&mrow[at..end])
                    .zip(&need_row[at..end])
                    .fold(false, |any, ((&v, &m), &n)| any | is_max(v, m, n))
            };
            // In a chunk that may hold one, the pixels that are maxima as a
            // bit mask built without branches, then its set bits in order
            // (a branch per pixel mispredicted on every other maximum).
            let hits = |at: usize| {
                let end = (at + 32).min(width);
                (at..end).fold(0u32, |mask, k| {
                    let hit = is_max(prow[k], mrow[k], need_row[k]);
                    mask | (u32::from(hit) << (k - at))
                })
            };
            let near = (0..width).step_by(32).filter(|&at| maybe(at));
            let set_bits = |at: usize| {
                let mut mask = hits(at);
                std::iter::from_fn(move || {
                    let bit = mask.trailing_zeros() as usize;
                    mask &= mask.wrapping_sub(1);
                    (bit < 32).then_some(at + bit)
                })
            };
            for k in near.flat_map(set_bits) {
                let v = prow[k];
                let x = x0 + k as i32;
                // A plateau: only its first pixel in scan order, so none of
                // the 5 x 5 neighbours before it (two rows above, two
                // pixels left) may be a maximum of the same level.
                let same_before = |ny: i32, xa: i32, xb: i32| {
                    let span = (ny * hw + xa) as usize..(ny * hw + xb) as usize;
                    p[span.clone()]
                        .iter()
                        .zip(&pmax[span])
                        .fold(false, |any, (&a, &m)| any | ((a == v) & (m == v)))
                };
                let (xa, xb) = ((x - 2).max(0), (x + 3).min(hw));
                if (y >= 2 && same_before(y - 2, xa, xb))
                    || (y >= 1 && same_before(y - 1, xa, xb))
                    || same_before(y, xa, x)
                {
                    continue;
                }
                let c = self.mean3(p, x, y) - self.background(x, y);
                if c >= f64::from(contrast) {
                    maxima.push((c, x, y));
                }
            }
        }
        let order = |a: &(f64, i32, i32), b: &(f64, i32, i32)| {
            b.0.total_cmp(&a.0).then((a.2, a.1).cmp(&(b.2, b.1)))
        };
        if maxima.len() > limit {
            maxima.select_nth_unstable_by(limit, order);
            maxima.truncate(limit);
        }
        maxima.sort_by(order);
        maxima
            .into_iter()
            .filter_map(|(cv, x, y)| {
                let (features, tissue) = self.stage1(p, half, x, y, cv)?;
                let logit = model.logit(&features);
                Some(Peak {
                    x,
                    y,
                    features,
                    tissue,
                    logit,
                    rank: logit,
                })
            })
            .collect()
    }

    fn stage1(&self, p: &[u8], bgr: &[u8], x: i32, y: i32, c: f64) -> Option<([f64; STAGE1], f64)> {
        let (hw, hh) = self.size();
        let lin = &*LINEAR;
        let n = RADII.len();
        // The profile of P on every ring (integer sums), then the colour
        // of the four rings the features use.
        let mut prof = [0.0f64; 10];
        let mut sq = [0.0f64; 10];
        // Clamped to the image only near its border (the rings reach
        // RADII's last radius).
        let reach = RADII[RADII.len() - 1];
        let inside = x >= reach && y >= reach && x + reach < hw && y + reach < hh;
        let at = |dx: i32, dy: i32| -> usize {
            if inside {
                return ((y + dy) * hw + x + dx) as usize;
            }
            let (px, py) = ((x + dx).clamp(0, hw - 1), (y + dy).clamp(0, hh - 1));
            (py * hw + px) as usize
        };
        for (k, ring) in RINGS.iter().enumerate() {
            let (mut s, mut s2) = (0u32, 0u32);
            for &(dx, dy) in ring {
                let v = u32::from(p[at(dx, dy)]);
                s += v;
                s2 += v * v;
            }
            let m = ring.len() as f64;
            prof[k] = f64::from(s) / m;
            sq[k] = f64::from(s2) / m;
        }
        // The spread of P on ring k (only three rings need it).
        let sd = |k: usize| (sq[k] - prof[k] * prof[k]).max(0.0).sqrt();
        let colour = |k: usize| -> Option<[f64; 3]> {
            let (mut cs, mut cn) = ([0.0f64; 3], 0u32);
            for &(dx, dy) in &RINGS[k] {
                let i = at(dx, dy);
                let q = &bgr[i * 3..i * 3 + 3];
                if q[0].max(q[1]) < CLIPPED {
                    cn += 1;
                    for ch in 0..3 {
                        cs[ch] += f64::from(lin[usize::from(q[ch])]);
                    }
                }
            }
            (cn >= 2).then(|| cs.map(|v| v / f64::from(cn)))
        };
        let tissue_p = 0.5 * (prof[n - 1] + prof[n - 2]);
        let pk = f64::from(p[(y * hw + x) as usize]);
        let dp = pk - tissue_p;
        if dp <= 1.0 {
            return None;
        }
        let tcol: [f64; 3] = match (colour(n - 2), colour(n - 1)) {
            (Some(a), Some(b)) => std::array::from_fn(|ch| 0.5 * (a[ch] + b[ch])),
            (Some(a), None) | (None, Some(a)) => a,
            (None, None) => return None,
        };
        let half = tissue_p + 0.5 * dp;
        let mut k = 1;
        while k < n - 2 && prof[k] >= half {
            k += 1;
        }
        let rh = RADII[k];
        let nearest =
            |r: i32| -> usize { (0..n).min_by_key(|&j| (RADII[j] - r).abs()).unwrap_or(0) };
        let (j1, j2) = (nearest(2 * rh), nearest(3 * rh));
        let glow1 = (prof[j1] - tissue_p) / dp;
        let glow2 = (prof[j2] - tissue_p) / dp;
        let aniso = sd(k) / dp.max(1.0);
        let red = |j: usize| -> f64 {
            match colour(j) {
                Some(c) => {
                    let a = [c[0] - tcol[0], c[1] - tcol[1], c[2] - tcol[2]];
                    a[2] / (a[0].abs() + a[1].abs() + a[2].abs() + 1e-4)
                }
                None => 0.0,
            }
        };
        let red1 = red(k);
        let red2 = red(j1.min(n - 3));
        let centre = &bgr[((y * hw + x) * 3) as usize..][..3];
        let sat0 = f64::from(u8::from(centre[2] >= CLIPPED));
        let tred = tcol[2] / (tcol[0] + tcol[1] + tcol[2] + 1e-4);
        let dprel = dp / (255.0 - tissue_p).max(1.0);
        let mono = f64::from(u8::from(
            (0..=k.min(n - 2)).all(|i| prof[i + 1] - prof[i] <= 2.0),
        ));
        Some((
            [
                c,
                dp,
                f64::from(rh),
                glow1,
                glow2,
                aniso,
                red1,
                red2,
                sat0,
                tred,
                tissue_p,
                dprel,
                mono,
                dp / (0.5 * (sd(n - 1) + sd(n - 2)) + 2.0),
            ],
            tissue_p,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{CV_8UC3, Scalar};

    /// A BGR frame of uniformly random bytes, seeded.
    pub(super) fn random_frame(w: i32, h: i32, seed: u64) -> Mat {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut img =
            Mat::new_rows_cols_with_default(h, w, CV_8UC3, Scalar::all(0.0)).expect("frame");
        for v in img.data_bytes_mut().expect("bytes") {
            *v = rng.random_range(0..=255);
        }
        img
    }

    /// The half image is the rounded 2 x 2 mean of the crop, (sum + 2) / 4
    /// per channel, and P its per-pixel level: what OpenCV's area resize
    /// and the planar P loop must give, on an odd-sized crop at an offset.
    #[test]
    fn the_half_image_is_the_rounded_2x2_mean_and_p_its_level() {
        let (w, h) = (97, 61);
        let img = random_frame(w, h, 11);
        let weights = Weights::new(0.6, 0.4, 220.0);
        let crop = Rect::new(3, 4, 91, 55);
        let mut s = SpotSearch::default();
        assert!(s.prepare(&img, crop, &weights).expect("prepare"));
        let (hw, hh) = s.size();
        assert_eq!((hw, hh), (45, 27));
        let (frame, half, p) = (
            img.data_bytes().expect("frame"),
            s.half.data_bytes().expect("half"),
            s.p.data_bytes().expect("P"),
        );
        let at = |x: i32, y: i32, c: i32| u32::from(frame[((y * w + x) * 3 + c) as usize]);
        for y in 0..hh {
            for x in 0..hw {
                let (fx, fy) = (crop.x + 2 * x, crop.y + 2 * y);
                let i = (y * hw + x) as usize;
                let mean: Vec<u8> = (0..3)
                    .map(|c| {
                        let sum = at(fx, fy, c)
                            + at(fx + 1, fy, c)
                            + at(fx, fy + 1, c)
                            + at(fx + 1, fy + 1, c);
                        ((sum + 2) >> 2) as u8
                    })
                    .collect();
                assert_eq!(&half[i * 3..i * 3 + 3], &mean[..], "half pixel ({x}, {y})");
                assert_eq!(p[i], weights.level(&mean), "P at ({x}, {y})");
            }
        }
    }

    /// A pinkish tissue frame with a white highlight (disc of radius 6 at
    /// (100, 100)) and a laser spot (white core, red halo, at (300, 200)),
    /// both added in linear light.
    fn frame() -> Mat {
        let (w, h) = (400, 300);
        let mut img = Mat::new_rows_cols_with_default(h, w, CV_8UC3, Scalar::all(0.0))
            .unwrap_or_else(|e| panic!("{e}"));
        let data = img.data_bytes_mut().unwrap_or_else(|e| panic!("{e}"));
        let lin = |v: f64| (v / 255.0).powf(2.2);
        let enc = |v: f64| (v.clamp(0.0, 1.0).powf(1.0 / 2.2) * 255.0).round() as u8;
        for y in 0..h {
            for x in 0..w {
                let tissue = [lin(120.0), lin(110.0), lin(170.0)];
                let dh = f64::from((x - 100).pow(2) + (y - 100).pow(2)).sqrt();
                let ds = f64::from((x - 300).pow(2) + (y - 200).pow(2)).sqrt();
                let white = (1.25 - dh / 6.0).clamp(0.0, 0.5) / 0.5;
                let e = 4.0 * ((-ds * ds / 8.0).exp() + 0.4 * (-ds / 5.0).exp());
                let mut px = [0.0; 3];
                for (c, t) in tissue.iter().enumerate() {
                    let laser = if c == 2 { e } else { 0.2 * e };
                    px[c] = (t + laser) * (1.0 - white) + 1.5 * white;
                }
                let i = ((y * w + x) * 3) as usize;
                for c in 0..3 {
                    data[i + c] = enc(px[c]);
                }
            }
        }
        img
    }

    #[test]
    fn the_spot_outscores_a_highlight_and_its_halo_reads_red() {
        let img = frame();
        let w = Weights::new(0.6, 0.4, 220.0);
        let mut s = SpotSearch::default();
        let full = Rect::new(0, 0, img.cols(), img.rows());
        assert!(s.prepare(&img, full, &w).unwrap_or(false));
        let peaks = s.peaks(full, 15, &STAGE1_MODEL);
        let near = |u: i32, v: i32| {
            peaks
                .iter()
                .find(|p| (2 * p.x - u).abs() <= 4 && (2 * p.y - v).abs() <= 4)
                .unwrap_or_else(|| panic!("no peak near ({u}, {v}) in {}", peaks.len()))
        };
        let (spot, highlight) = (near(300, 200), near(100, 100));
        // red1: the share of red in the light added in the halo ring; white
        // light adds about a third to each channel (less to red here: the
        // tissue is reddest, so red has the least headroom), the laser with
        // 20 % crosstalk 1 / 1.4.
        let red1 = STAGE1_NAMES.iter().position(|&n| n == "red1").unwrap_or(0);
        assert!(spot.features[red1] > 0.6, "{:?}", spot.features);
        assert!(highlight.features[red1] < 0.34, "{:?}", highlight.features);
        assert!(spot.logit > highlight.logit);
        let (cs, ch) = (
            s.stage2(spot, 40, &STAGE2_FOREST)
                .unwrap_or_else(|| panic!("spot region")),
            s.stage2(highlight, 40, &STAGE2_FOREST)
                .unwrap_or_else(|| panic!("highlight")),
        );
        assert!(cs.logit > ch.logit, "{} vs {}", cs.logit, ch.logit);
        assert!(
            (cs.u - 300.0).hypot(cs.v - 200.0) < 2.0,
            "{:?}",
            (cs.u, cs.v)
        );
    }

    #[test]
    fn a_cap_on_the_maxima_keeps_the_strongest_contrast() {
        let img = random_frame(160, 120, 5);
        let mut s = SpotSearch::default();
        let full = Rect::new(0, 0, img.cols(), img.rows());
        assert!(
            s.prepare(&img, full, &Weights::new(0.6, 0.4, 220.0))
                .unwrap_or(false)
        );
        let all = s.peaks_up_to(full, 1, &STAGE1_MODEL, usize::MAX);
        assert!(all.len() > 20, "{} maxima", all.len());
        let at = |p: &[Peak]| p.iter().map(|q| (q.x, q.y)).collect::<Vec<_>>();
        let capped = s.peaks_up_to(full, 1, &STAGE1_MODEL, 10);
        assert_eq!(at(&capped), at(&all[..10]));
        assert!(all.windows(2).all(|w| w[0].features[0] >= w[1].features[0]));
    }
}
