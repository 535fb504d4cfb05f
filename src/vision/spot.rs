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
//! constants below and writes `spot_stage1.forest` and
//! `spot_stage2.forest`. Stage-1 features are clamped to the range seen in
//! the fit and standardised, so a frame unlike the corpus cannot drive a
//! score to an extreme through one feature; the forests' leaves are
//! bounded by construction.

use opencv::core::{Mat, Rect};
use opencv::imgproc;
use opencv::prelude::*;

use super::boost::Forest;
use super::candidates::Weights;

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

/// Histograms of P and of the three colour bytes over a set of pixels.
struct Levels {
    p: [u32; 256],
    colour: [[u32; 256]; 3],
    n: usize,
}

impl Default for Levels {
    fn default() -> Self {
        Self {
            p: [0; 256],
            colour: [[0; 256]; 3],
            n: 0,
        }
    }
}

impl Levels {
    fn add(&mut self, p: u8, bgr: &[u8]) {
        self.p[usize::from(p)] += 1;
        for (h, &v) in self.colour.iter_mut().zip(bgr) {
            h[usize::from(v)] += 1;
        }
        self.n += 1;
    }

    /// The value of rank n / 2 in `hist` (the upper median, as
    /// `select_nth_unstable(n / 2)` picks).
    fn median(&self, hist: &[u32; 256]) -> u8 {
        let mid = self.n / 2;
        let mut below = 0usize;
        for (v, &c) in hist.iter().enumerate() {
            below += c as usize;
            if below > mid {
                return v as u8;
            }
        }
        u8::MAX
    }
}

/// A logistic model on clamped, standardised features.
#[derive(Debug, Clone, Copy)]
pub struct Model<const N: usize> {
    pub lo: [f64; N],
    pub hi: [f64; N],
    pub mean: [f64; N],
    pub sd: [f64; N],
    pub w: [f64; N],
    pub b: f64,
}

impl<const N: usize> Model<N> {
    /// Log-odds that the features belong to the spot.
    pub fn logit(&self, x: &[f64; N]) -> f64 {
        let mut s = self.b;
        for (i, &xi) in x.iter().enumerate() {
            let v = xi.clamp(self.lo[i], self.hi[i]);
            s += self.w[i] * (v - self.mean[i]) / self.sd[i];
        }
        s
    }
}

/// Logistic function.
pub fn probability(logit: f64) -> f64 {
    1.0 / (1.0 + (-logit).exp())
}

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

/// A stage-2 candidate: region of P on the half image.
#[derive(Debug, Clone)]
pub struct Candidate {
    /// Region centroid, full-resolution pixels of the whole frame.
    pub u: f64,
    pub v: f64,
    /// The peak the region grew from (its brightest pixel on the half
    /// image), full-resolution pixels of the whole frame.
    pub peak_u: f64,
    pub peak_v: f64,
    /// Equivalent radius of the half-image region, full-resolution pixels.
    pub radius: f64,
    /// Peak P and tissue P.
    pub peak: f64,
    pub tissue: f64,
    pub features: [f64; STAGE2],
    pub logit: f64,
}

/// A region grown on the half image: size, centroid, second moments
/// (with a pixel's own variance), bounding box and red-clipped pixels.
#[derive(Debug, Clone, Copy)]
struct Flood {
    n: f64,
    cx: f64,
    cy: f64,
    vxx: f64,
    vyy: f64,
    vxy: f64,
    bbox: (i32, i32, i32, i32),
    sat: u32,
}

impl Flood {
    /// Ratio of the principal axes (1 for a disc).
    fn elongation(&self) -> f64 {
        if self.n < 3.0 {
            return 1.0;
        }
        let tr = self.vxx + self.vyy;
        let det = (self.vxx * self.vyy - self.vxy * self.vxy).max(1e-9);
        let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
        ((tr / 2.0 + disc) / (tr / 2.0 - disc).max(1e-9)).sqrt()
    }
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

    /// The 8-connected region of half-image pixels with P >= `level` grown
    /// from (sx, sy) within +-40 half pixels, marked with a new stamp in
    /// `mark`; `None` when it exceeds [`MAX_REGION_PX`] (not a compact
    /// spot: bright tissue, a large highlight).
    fn flood(&mut self, sx: i32, sy: i32, level: u8) -> Option<Flood> {
        const REACH: i32 = 40;
        let (hw, hh) = self.size();
        let p = self.p.data_bytes().ok()?;
        let bgr = self.half.data_bytes().ok()?;
        let (wx0, wy0) = ((sx - REACH).max(0), (sy - REACH).max(0));
        let (wx1, wy1) = ((sx + REACH + 1).min(hw), (sy + REACH + 1).min(hh));
        self.mark.resize((hw * hh) as usize, 0);
        let seed = (sy * hw + sx) as usize;
        if self
            .overflowed
            .iter()
            .any(|&(st, l)| st == self.mark[seed] && l >= level)
        {
            return None;
        }
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.mark.iter_mut().for_each(|m| *m = 0);
            self.overflowed.clear();
            self.stamp = 1;
        }
        let stamp = self.stamp;
        let mark = &mut self.mark;
        // Scanline fill: each popped seed is extended to its whole run on
        // its row, then one seed per run of fillable pixels is pushed for
        // the rows above and below (from one pixel left of the run to one
        // right: 8-connected). The first seed is taken whatever its level.
        let fillable = |mark: &[u16], i: usize| mark[i] != stamp && p[i] >= level;
        self.stack.clear();
        self.stack.push((sx, sy));
        let (mut n, mut mx, mut my, mut mxx, mut myy, mut mxy) =
            (0i64, 0i64, 0i64, 0i64, 0i64, 0i64);
        let (mut bx0, mut by0, mut bx1, mut by1) = (sx, sy, sx, sy);
        let mut sat = 0u32;
        while let Some((x, y)) = self.stack.pop() {
            let row = y * hw;
            if mark[(row + x) as usize] == stamp {
                continue;
            }
            let (mut l, mut r) = (x, x);
            while l > wx0 && fillable(mark, (row + l - 1) as usize) {
                l -= 1;
            }
            while r + 1 < wx1 && fillable(mark, (row + r + 1) as usize) {
                r += 1;
            }
            for xi in l..=r {
                let i = (row + xi) as usize;
                mark[i] = stamp;
                let (fx, fy) = (i64::from(xi), i64::from(y));
                mx += fx;
                mxx += fx * fx;
                mxy += fx * fy;
                sat += u32::from(bgr[i * 3 + 2] >= CLIPPED);
            }
            let len = i64::from(r - l + 1);
            n += len;
            my += len * i64::from(y);
            myy += len * i64::from(y) * i64::from(y);
            if n as f64 > MAX_REGION_PX {
                self.overflowed.push((stamp, level));
                return None;
            }
            (bx0, by0, bx1, by1) = (bx0.min(l), by0.min(y), bx1.max(r), by1.max(y));
            for ny in [y - 1, y + 1] {
                if ny < wy0 || ny >= wy1 {
                    continue;
                }
                let (mut xi, end) = ((l - 1).max(wx0), (r + 1).min(wx1 - 1));
                while xi <= end {
                    if fillable(mark, (ny * hw + xi) as usize) {
                        self.stack.push((xi, ny));
                        while xi <= end && fillable(mark, (ny * hw + xi) as usize) {
                            xi += 1;
                        }
                    } else {
                        xi += 1;
                    }
                }
            }
        }
        // Integer sums are exact; the moments are taken in f64.
        let [n, mx, my, mxx, myy, mxy] = [n, mx, my, mxx, myy, mxy].map(|v| v as f64);
        let (cx, cy) = (mx / n, my / n);
        Some(Flood {
            n,
            cx,
            cy,
            vxx: mxx / n - cx * cx + 0.08,
            vyy: myy / n - cy * cy + 0.08,
            vxy: mxy / n - cx * cy,
            bbox: (bx0, by0, bx1, by1),
            sat,
        })
    }

    /// Stage 2 for one peak: the region of P above half-way between its
    /// peak and the tissue (or three quarters, see below), and its
    /// features; `None` when no compact region grows or the tissue ring
    /// holds no pixel.
    pub fn stage2(
        &mut self,
        peak: &Peak,
        gradient_threshold: i32,
        model: &Forest,
    ) -> Option<Candidate> {
        let (hw, hh) = self.size();
        // The brightest pixel next to the maximum of C seeds the region.
        let (mut sx, mut sy, mut pk) = (peak.x, peak.y, 0u8);
        {
            let p = self.p.data_bytes().ok()?;
            for y in (peak.y - 1).max(0)..=(peak.y + 1).min(hh - 1) {
                for x in (peak.x - 1).max(0)..=(peak.x + 1).min(hw - 1) {
                    let v = p[(y * hw + x) as usize];
                    if v > pk {
                        (sx, sy, pk) = (x, y, v);
                    }
                }
            }
        }
        let pkf = f64::from(pk);
        // The paper's binary image of P at a level relative to the spot:
        // half-way between peak and tissue (at most 220, so a clipped core
        // keeps its halo), never below a quarter of the way (bright tissue
        // would otherwise flood in). A region that floods beyond a spot's
        // size or runs into a neighbour (elongated) is grown again at
        // three quarters of the way: the spot's core without the neighbour.
        let at = |f: f64| {
            (peak.tissue + f * (pkf - peak.tissue))
                .ceil()
                .clamp(0.0, 255.0) as u8
        };
        let half_way = ((0.5 * (pkf + peak.tissue)).min(220.0).ceil() as u8).max(at(0.25));
        let region = match self.flood(sx, sy, half_way) {
            Some(r) if r.elongation() <= RETRY_ELONGATION => r,
            _ => self.flood(sx, sy, at(0.75))?,
        };
        let Flood {
            n,
            cx,
            cy,
            bbox: (bx0, by0, bx1, by1),
            sat,
            ..
        } = region;
        let elong = region.elongation();
        let stamp = self.stamp;
        let mark = &self.mark;
        let p = self.p.data_bytes().ok()?;
        let bgr = self.half.data_bytes().ok()?;
        let lin = &*LINEAR;
        let (bw, bh) = (bx1 - bx0 + 1, by1 - by0 + 1);
        let fill = n / f64::from(bw * bh);
        let r = (n / std::f64::consts::PI).sqrt();
        let r0 = r.max(1.0);
        // Rings around the centroid: halo 1 [r0, 2 r0 + 1), halo 2
        // [2 r0 + 1, 3 r0 + 2), tissue [3 r0 + 2, 4.5 r0 + 4).
        // (all capped at RING_REACH half pixels), in one pass with a stride
        // that keeps about 1600 pixels.
        let outer = (4.5 * r0 + 4.0).min(RING_REACH);
        let reach = outer.ceil() as i32;
        let (rx0, ry0) = (((cx as i32) - reach).max(0), ((cy as i32) - reach).max(0));
        let (rx1, ry1) = (
            ((cx as i32) + reach + 1).min(hw),
            ((cy as i32) + reach + 1).min(hh),
        );
        let area = f64::from((rx1 - rx0) * (ry1 - ry0));
        let step = ((area / 1600.0).sqrt().floor() as usize).max(1);
        let bands = [
            (r0 * r0, (2.0 * r0 + 1.0).powi(2)),
            ((2.0 * r0 + 1.0).powi(2), (3.0 * r0 + 2.0).powi(2)),
            ((3.0 * r0 + 2.0).min(outer - 1.0).powi(2), outer * outer),
        ];
        // The tissue band's P and colour bytes as histograms: their
        // medians without sorting (the linear colour's median is the
        // linear value of the byte's median, LINEAR being monotonic).
        let mut tis = Levels::default();
        // Per halo band: sum of P, count, sum of linear colour, count.
        let mut acc = [(0.0f64, 0u32, [0.0f64; 3], 0u32); 2];
        for y in (ry0..ry1).step_by(step) {
            let dy2 = (f64::from(y) - cy).powi(2);
            // The region's own pixels lie in its bounding box: outside it
            // the (cache-cold) marks need not be read.
            let row_in_box = (by0..=by1).contains(&y);
            for x in (rx0..rx1).step_by(step) {
                let d2 = (f64::from(x) - cx).powi(2) + dy2;
                if d2 < bands[0].0 || d2 >= outer * outer {
                    continue;
                }
                let i = (y * hw + x) as usize;
                if row_in_box && (bx0..=bx1).contains(&x) && mark[i] == stamp {
                    continue;
                }
                let q = &bgr[i * 3..i * 3 + 3];
                if d2 >= bands[2].0 {
                    tis.add(p[i], q);
                    continue;
                }
                let Some(k) = (0..2).find(|&k| d2 < bands[k].1) else {
                    continue;
                };
                let a = &mut acc[k];
                a.0 += f64::from(p[i]);
                a.1 += 1;
                if q[0].max(q[1]) < CLIPPED {
                    a.3 += 1;
                    for ch in 0..3 {
                        a.2[ch] += f64::from(lin[usize::from(q[ch])]);
                    }
                }
            }
        }
        if tis.n < 8 {
            return None;
        }
        let tcol = [0, 1, 2].map(|ch| f64::from(lin[usize::from(tis.median(&tis.colour[ch]))]));
        let tp = f64::from(tis.median(&tis.p));
        // The tissue's own texture: a spot stands out of it, a texture peak
        // does not (mean absolute deviation of the tissue band's P).
        let texture = tis
            .p
            .iter()
            .enumerate()
            .map(|(v, &c)| f64::from(c) * (v as f64 - tp).abs())
            .sum::<f64>()
            / tis.n as f64;
        let ring = |k: usize| -> (f64, f64, f64) {
            let (ps, pn, cs, cn) = acc[k];
            if pn == 0 {
                return (0.0, 0.0, 0.0);
            }
            let glow = (ps / f64::from(pn) - tp) / (pkf - tp).max(1.0);
            if cn < 2 {
                return (0.0, 0.0, glow);
            }
            let a = [0, 1, 2].map(|ch| cs[ch] / f64::from(cn) - tcol[ch]);
            let red = a[2] / (a[0].abs() + a[1].abs() + a[2].abs() + 1e-4);
            let rg = (a[2] - a[1].max(a[0])) / (tcol[0].max(tcol[1]).max(tcol[2]) + 0.02);
            (red, rg, glow)
        };
        let (rr1, rg1, glow1) = ring(0);
        let (rr2, rg2, glow2) = ring(1);
        let bbox = Rect::new(bx0, by0, bw, bh);
        // The paper's mean gradient, read on a grid of at most ~400 points.
        let gstep = ((f64::from(bw * bh) / 400.0).sqrt().floor() as usize).max(1);
        let grad =
            super::intensity_gradient::mean_gradient(bgr, hw, hh, bbox, gradient_threshold, gstep)
                / 255.0;
        let tred = tcol[2] / (tcol[0] + tcol[1] + tcol[2] + 1e-4);
        let features = [
            peak.rank,
            pkf - tp,
            r,
            elong,
            fill,
            f64::from(sat) / n,
            rr1,
            rr2,
            rg1,
            rg2,
            glow1,
            glow2,
            grad,
            tred,
            tp,
            (pkf - tp) / (255.0 - tp).max(1.0),
            (pkf - tp) / (texture + 2.0),
        ];
        let (ox, oy) = self.origin;
        Some(Candidate {
            u: f64::from(ox) + 2.0 * cx + 0.5,
            v: f64::from(oy) + 2.0 * cy + 0.5,
            peak_u: f64::from(ox + 2 * sx) + 0.5,
            peak_v: f64::from(oy + 2 * sy) + 0.5,
            radius: 2.0 * r,
            peak: pkf,
            tissue: tp,
            features,
            logit: model.logit(&features),
        })
    }
}

/// Fits a logistic model (L2-regularised, full-batch gradient descent) on
/// `x` with labels `y`: features are clamped to their 0.5-99.5 percentiles
/// and standardised first. Used by the reproducible fit (see module doc).
#[allow(clippy::needless_range_loop)] // index loops over N features read best
pub fn fit_logistic<const N: usize>(x: &[[f64; N]], y: &[bool], l2: f64, iters: usize) -> Model<N> {
    let m = x.len().max(1);
    let mut lo = [0.0; N];
    let mut hi = [0.0; N];
    for i in 0..N {
        let mut col: Vec<f64> = x.iter().map(|r| r[i]).collect();
        col.sort_by(f64::total_cmp);
        let q = |f: f64| {
            col.get(((col.len() as f64 - 1.0) * f).round() as usize)
                .copied()
        };
        lo[i] = q(0.005).unwrap_or(0.0);
        hi[i] = q(0.995).unwrap_or(0.0);
    }
    let clamped: Vec<[f64; N]> = x
        .iter()
        .map(|r| std::array::from_fn(|i| r[i].clamp(lo[i], hi[i])))
        .collect();
    let mut mean = [0.0; N];
    let mut sd = [0.0; N];
    for i in 0..N {
        mean[i] = clamped.iter().map(|r| r[i]).sum::<f64>() / m as f64;
        let var = clamped
            .iter()
            .map(|r| (r[i] - mean[i]).powi(2))
            .sum::<f64>()
            / m as f64;
        sd[i] = var.sqrt().max(1e-9);
    }
    let z: Vec<[f64; N]> = clamped
        .iter()
        .map(|r| std::array::from_fn(|i| (r[i] - mean[i]) / sd[i]))
        .collect();
    let (mut w, mut b) = ([0.0; N], 0.0);
    let rate = 0.5;
    for _ in 0..iters {
        let mut gw = [0.0; N];
        let mut gb = 0.0;
        for (row, &t) in z.iter().zip(y) {
            let s = b + (0..N).map(|i| w[i] * row[i]).sum::<f64>();
            let g = probability(s) - f64::from(u8::from(t));
            for i in 0..N {
                gw[i] += g * row[i];
            }
            gb += g;
        }
        for i in 0..N {
            w[i] -= rate * (gw[i] / m as f64 + l2 * w[i]);
        }
        b -= rate * gb / m as f64;
    }
    Model {
        lo,
        hi,
        mean,
        sd,
        w,
        b,
    }
}

/// Rust source of a model constant (for pasting the fit into this file).
pub fn model_source<const N: usize>(name: &str, m: &Model<N>) -> String {
    let arr = |a: &[f64; N]| {
        a.iter()
            .map(|v| format!("{v:.6e}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    format!(
        "pub const {name}: Model<{N}> = Model {{\n    lo: [{}],\n    hi: [{}],\n    mean: [{}],\n    sd: [{}],\n    w: [{}],\n    b: {:.6e},\n}};\n",
        arr(&m.lo),
        arr(&m.hi),
        arr(&m.mean),
        arr(&m.sd),
        arr(&m.w),
        m.b
    )
}

// stage 1: 1252791 samples, 8563 positive; its forest: 260810 samples, 8169 positive; stage 2: 43080 samples, 6758 positive
/// Stage-1 model, fitted on the tune corpus ([`super::spot_fit`]).
pub const STAGE1_MODEL: Model<14> = Model {
    lo: [
        2.010860e1,
        6.406250e0,
        1.000000e0,
        -7.703016e-1,
        -7.750760e-1,
        1.011509e-1,
        -6.057636e-1,
        -8.614969e-1,
        0.000000e0,
        1.276704e-1,
        2.000000e1,
        6.280508e-2,
        0.000000e0,
        3.994715e-1,
    ],
    hi: [
        1.882301e2,
        2.101562e2,
        1.500000e1,
        5.862069e-1,
        5.628627e-1,
        1.651691e0,
        9.396437e-1,
        9.378452e-1,
        1.000000e0,
        9.363721e-1,
        2.366562e2,
        1.000000e0,
        1.000000e0,
        1.895864e1,
    ],
    mean: [
        5.541776e1,
        5.865133e1,
        6.825197e0,
        2.629981e-2,
        -2.874649e-2,
        5.435556e-1,
        4.430903e-1,
        3.224451e-1,
        3.579376e-1,
        5.105874e-1,
        1.350622e2,
        5.409684e-1,
        9.387368e-1,
        1.988670e0,
    ],
    sd: [
        3.483084e1,
        4.141517e1,
        4.291130e0,
        2.136195e-1,
        1.896536e-1,
        2.727086e-1,
        2.703123e-1,
        4.016897e-1,
        4.793937e-1,
        2.012077e-1,
        5.342425e1,
        3.084310e-1,
        2.398125e-1,
        2.152330e0,
    ],
    w: [
        3.712399e-1,
        -1.838287e-1,
        2.138058e-1,
        -1.360668e-1,
        2.753984e-3,
        -1.212719e0,
        1.459207e0,
        1.329920e-1,
        3.780474e-1,
        -1.547662e-1,
        5.063920e-1,
        8.045459e-1,
        1.117390e-1,
        3.954666e-1,
    ],
    b: -6.911730e0,
};
/// Stage-1 forest: ranks the [`STAGE1_RERANK`] best peaks of the logistic
/// model again, on the same features, fitted on the tune corpus
/// ([`super::spot_fit`]), stored in `spot_stage1.forest`. Why a second
/// ranking: stage 2 sees only [`STAGE2_KEEP`] peaks, and a weighted sum of
/// the stage-1 features placed the spot lower than that in 13 % of the
/// validation frames whose spot has a peak (red tissue, where the halo's
/// red share means little, and strong texture); the forest, in 6 %.
pub static STAGE1_FOREST: std::sync::LazyLock<Forest> = std::sync::LazyLock::new(|| {
    Forest::parse(include_str!("spot_stage1.forest"))
        .expect("spot_stage1.forest is checked by the unit test `the_stored_forests_parse`")
});

/// The models of the spot score: the built-in ones, or those of a fit.
#[derive(Debug, Clone, Copy)]
pub struct Models<'a> {
    pub stage1: &'a Model<STAGE1>,
    pub rerank: &'a Forest,
    pub stage2: &'a Forest,
    /// Peaks whose logistic log-odds are below this never reach stage 2.
    pub floor: f64,
}

impl Models<'static> {
    /// The models fitted into the source (this module's constants).
    pub fn builtin() -> Self {
        Self {
            stage1: &STAGE1_MODEL,
            rerank: &STAGE1_FOREST,
            stage2: &STAGE2_FOREST,
            floor: STAGE1_FLOOR,
        }
    }
}

/// The peaks the stage-1 forest ranks again (indices, best first): the
/// [`STAGE1_RERANK`] best by the logistic log-odds at or above `floor`.
/// Ties keep the order of C (a stable sort of indices).
pub fn rerank_shortlist(peaks: &[Peak], floor: f64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..peaks.len())
        .filter(|&i| peaks[i].logit >= floor)
        .collect();
    order.sort_by(|&a, &b| peaks[b].logit.total_cmp(&peaks[a].logit));
    order.truncate(STAGE1_RERANK);
    order
}

/// The order in which stage 2 tries `peaks` (indices, best first): the
/// [`rerank_shortlist`] ranked again by the stage-1 forest, whose log-odds
/// each of them keeps in [`Peak::rank`].
pub fn stage2_order(peaks: &mut [Peak], models: &Models) -> Vec<usize> {
    let mut order = rerank_shortlist(peaks, models.floor);
    let features: Vec<&[f64]> = order.iter().map(|&i| &peaks[i].features[..]).collect();
    for (&i, rank) in order.iter().zip(models.rerank.logits(&features)) {
        peaks[i].rank = rank;
    }
    order.sort_by(|&a, &b| peaks[b].rank.total_cmp(&peaks[a].rank));
    order
}

/// Stage-2 model: a boosted forest fitted on the tune corpus
/// ([`super::spot_fit`]), stored in `spot_stage2.forest`.
pub static STAGE2_FOREST: std::sync::LazyLock<Forest> = std::sync::LazyLock::new(|| {
    Forest::parse(include_str!("spot_stage2.forest"))
        .expect("spot_stage2.forest is checked by the unit test `the_stored_forests_parse`")
});
/// Stage 2 skips peaks scoring below this in stage 1 (the 1st percentile
/// of the spots' stage-1 scores in the fit).
pub const STAGE1_FLOOR: f64 = -7.1109;

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{CV_8UC3, Scalar};

    /// A BGR frame of uniformly random bytes, seeded.
    fn random_frame(w: i32, h: i32, seed: u64) -> Mat {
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

    /// The scanline flood grows exactly the 8-connected region within its
    /// window that a plain pixel-by-pixel fill grows, and a seed inside a
    /// region that already overflowed at the same level is not grown again.
    /// A search prepared on a seeded random 160 x 120 frame.
    fn prepared_random_search() -> SpotSearch {
        let (w, h) = (160, 120);
        let img = random_frame(w, h, 5);
        let mut s = SpotSearch::default();
        assert!(
            s.prepare(&img, Rect::new(0, 0, w, h), &Weights::new(0.6, 0.4, 220.0))
                .expect("prepare")
        );
        s
    }

    #[test]
    fn the_scanline_flood_is_the_8_connected_region() {
        let mut s = prepared_random_search();
        let (hw, hh) = s.size();
        let p = s.p.data_bytes().expect("P").to_vec();
        let (mut grown, mut overflowed) = (0, 0);
        for (sx, sy, level) in [
            (40, 30, 120u8),
            (10, 50, 140),
            (70, 5, 100),
            (35, 35, 160),
            (20, 20, 175),
            (60, 40, 185),
            (5, 5, 200),
        ] {
            // Reference: 8-connected breadth-first fill within +-40.
            let (wx0, wy0, wx1, wy1) = (
                (sx - 40).max(0),
                (sy - 40).max(0),
                (sx + 41).min(hw),
                (sy + 41).min(hh),
            );
            let mut seen = vec![false; (hw * hh) as usize];
            let mut todo = vec![(sx, sy)];
            seen[(sy * hw + sx) as usize] = true;
            let (mut n, mut mx) = (0usize, 0i64);
            while let Some((x, y)) = todo.pop() {
                n += 1;
                mx += i64::from(x);
                for ny in (y - 1).max(wy0)..=(y + 1).min(wy1 - 1) {
                    for nx in (x - 1).max(wx0)..=(x + 1).min(wx1 - 1) {
                        let i = (ny * hw + nx) as usize;
                        if !seen[i] && p[i] >= level {
                            seen[i] = true;
                            todo.push((nx, ny));
                        }
                    }
                }
            }
            match s.flood(sx, sy, level) {
                Some(f) => {
                    assert!(n as f64 <= MAX_REGION_PX);
                    assert_eq!(f.n as usize, n, "seed ({sx}, {sy}) level {level}");
                    assert!((f.cx - mx as f64 / n as f64).abs() < 1e-9);
                    grown += 1;
                }
                None => {
                    assert!(
                        n as f64 > MAX_REGION_PX,
                        "seed ({sx}, {sy}) level {level}: {n}"
                    );
                    assert!(s.flood(sx, sy, level).is_none());
                    assert!(s.overflowed.len() == 1, "the second call was skipped");
                    s.overflowed.clear();
                    overflowed += 1;
                }
            }
        }
        assert!(
            grown > 0 && overflowed > 0,
            "grown {grown}, overflowed {overflowed}"
        );
    }

    #[test]
    fn floods_across_the_stamp_wrap_find_the_same_regions() {
        let mut s = prepared_random_search();
        let seeds = [(10, 50, 140u8), (40, 30, 120), (35, 35, 160), (70, 5, 100)];
        let flood = |s: &mut SpotSearch, k: usize| {
            let (x, y, level) = seeds[k];
            s.flood(x, y, level).map(|f| (f.n, f.bbox))
        };
        // The first floods leave the marks 1..=4. Past the wrap the stamps
        // start again at 1, which the second flood takes, the first
        // seed's: its stale marks would hide its whole region.
        let fresh: Vec<_> = (0..seeds.len()).map(|k| flood(&mut s, k)).collect();
        assert!(fresh[0].is_some());
        s.stamp = u16::MAX - 1;
        for k in [1, 0, 2, 3] {
            assert_eq!(flood(&mut s, k), fresh[k], "seed {k}");
        }
        assert!(s.stamp < 8, "the stamp wrapped");
    }

    /// Peaks whose logistic log-odds fall with their index; feature 0 is
    /// 1 for the `marked` ones, 0 for the rest.
    fn ranked_peaks(n: usize, marked: &[usize]) -> Vec<Peak> {
        (0..n)
            .map(|i| {
                let mut features = [0.0; STAGE1];
                features[0] = f64::from(u8::from(marked.contains(&i)));
                Peak {
                    x: i as i32,
                    y: 0,
                    features,
                    tissue: 0.0,
                    logit: -(i as f64),
                    rank: -(i as f64),
                }
            })
            .collect()
    }

    #[test]
    fn the_stage1_forest_reorders_only_the_logistic_shortlist() {
        // One tree that says +1 where feature 0 > 0.5 and -1 elsewhere.
        let inner = vec!["0:5e-1"; 15].join(" ");
        let mut leaves = vec!["0"; 16];
        (leaves[0], leaves[15]) = ("-1", "1");
        let text = format!("forest {STAGE1} 0 1\n{inner} | {}\n", leaves.join(" "));
        let rerank = Forest::parse(&text).expect("parses");
        let models = Models {
            rerank: &rerank,
            floor: -48.0,
            ..Models::builtin()
        };
        // Marked: one inside the shortlist (logistic rank 30), one beyond it
        // (rank 45), one below the floor (rank 49).
        let mut peaks = ranked_peaks(50, &[30, 45, 49]);
        let order = stage2_order(&mut peaks, &models);
        assert_eq!(order.len(), STAGE1_RERANK);
        assert_eq!(order[0], 30, "the forest's favourite comes first");
        assert_eq!(peaks[30].rank, 1.0);
        assert!(!order.contains(&45) && !order.contains(&49));
        // The others keep the logistic order among themselves.
        let rest: Vec<usize> = (0..STAGE1_RERANK).filter(|&i| i != 30).collect();
        assert_eq!(order[1..], rest[..]);
        // Beyond the shortlist no forest ran: the logistic log-odds stay.
        assert_eq!(peaks[45].rank, -45.0);
    }

    #[test]
    fn the_stored_forests_parse() {
        let stage1 = Forest::parse(include_str!("spot_stage1.forest")).expect("parses");
        assert_eq!(stage1.features(), STAGE1);
        let stage2 = Forest::parse(include_str!("spot_stage2.forest")).expect("parses");
        assert_eq!(stage2.features(), STAGE2);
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
    fn the_histogram_median_is_the_sorted_median() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        for n in [1usize, 2, 7, 8, 255, 1000] {
            let pixels: Vec<[u8; 4]> = (0..n).map(|_| rng.random()).collect();
            let mut levels = Levels::default();
            for px in &pixels {
                levels.add(px[0], &px[1..]);
            }
            let sorted = |k: usize| {
                let mut v: Vec<u8> = pixels.iter().map(|px| px[k]).collect();
                *v.select_nth_unstable(n / 2).1
            };
            assert_eq!(levels.median(&levels.p), sorted(0), "n = {n}");
            for ch in 0..3 {
                assert_eq!(levels.median(&levels.colour[ch]), sorted(ch + 1), "n = {n}");
            }
        }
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

    #[test]
    fn logistic_fit_separates_an_informative_feature() {
        // Feature 0 decides the label, feature 1 is noise.
        let x: Vec<[f64; 2]> = (0..200)
            .map(|i| [f64::from(i % 2) + 0.1 * f64::from(i % 7), f64::from(i % 5)])
            .collect();
        let y: Vec<bool> = (0..200).map(|i| i % 2 == 1).collect();
        let m = fit_logistic(&x, &y, 1e-3, 2000);
        assert!(m.w[0] > 1.0 && m.w[0].abs() > 5.0 * m.w[1].abs(), "{m:?}");
        assert!(probability(m.logit(&[1.2, 3.0])) > 0.9);
        assert!(probability(m.logit(&[0.1, 3.0])) < 0.1);
        // Clamping: an extreme value cannot push the score beyond the fit's range.
        assert_eq!(m.logit(&[1e9, 0.0]), m.logit(&[m.hi[0], 0.0]));
    }
}
