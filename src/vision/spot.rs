//! Candidate spots on a half-resolution image and the learned spot score of
//! the intensity+gradient detector (issue 10, second round).
//!
//! The laser spot is light *added* to the tissue: a bright, round, smooth
//! peak of P = lambda I + mu R over its surroundings, with a halo that adds
//! mostly red light. On real photographs hundreds of other places are local
//! peaks of P (texture, edges, specular highlights), so no single absolute or
//! relative level separates the spot from them. Here:
//!
//! 1. the frame (or a window of it) is halved with `pyrDown`; P is computed
//!    per pixel; its local contrast C = box3(P) - box61(P) (61 half pixels =
//!    122 px: wider than the largest spot with its halo);
//! 2. every local maximum of C (5 x 5) with C >= `spot_contrast` is a
//!    candidate (at most [`MAX_MAXIMA`], strongest first);
//! 3. *stage 1*: each candidate's radial profile of P and of the colour in
//!    linear light (rings of 0-20 half pixels) gives [`STAGE1`] cheap
//!    features (contrast, half-maximum radius, glow, anisotropy, the share
//!    of red in the light added in the halo relative to the tissue ring,
//!    red saturation at the peak, ...); a logistic model scores them;
//! 4. *stage 2*: for the best [`STAGE2_KEEP`] of stage 1, the region of P
//!    above half-way between peak and tissue (the paper's binary image of P,
//!    with a relative level) gives [`STAGE2`] features: area, elongation,
//!    fill of its bounding box, red saturation, the halo's added light in
//!    two rings, glow, and **the paper's mean thresholded gradient** over
//!    the region's bounding rectangle; a second logistic model gives the
//!    probability that the candidate is the spot.
//!
//! Both models were fitted on the tune half of the real-photograph corpus
//! only (`scripts/build_real_corpus.py`; the fit is reproducible with
//! `CTRVS_FIT_DIR=/tmp/corpus/tune cargo test --release --test vision_eval
//! -- --ignored fit_spot_score --nocapture`, which prints the constants
//! below). Features are clamped to the range seen in the fit and
//! standardised, so a frame unlike the corpus cannot drive a score to an
//! extreme through one feature.

use opencv::core::{Mat, Rect, Size};
use opencv::imgproc;
use opencv::prelude::*;

use super::candidates::Weights;

/// Local maxima of C analysed per frame, strongest first.
pub const MAX_MAXIMA: usize = 400;
/// Candidates of stage 1 passed on to stage 2.
pub const STAGE2_KEEP: usize = 8;
/// Number of stage-1 features.
pub const STAGE1: usize = 13;
/// Number of stage-2 features.
pub const STAGE2: usize = 16;

/// Stage-1 feature names, in order.
pub const STAGE1_NAMES: [&str; STAGE1] = [
    "C", "dP", "rh", "glow1", "glow2", "aniso", "red1", "red2", "sat0", "tred", "tP", "dPrel",
    "mono",
];
/// Stage-2 feature names, in order.
pub const STAGE2_NAMES: [&str; STAGE2] = [
    "s1", "dP", "r", "elong", "fill", "satR", "rr1", "rr2", "rg1", "rg2", "glow1", "glow2", "grad",
    "tred", "tP", "dPrel",
];

/// Radii of the profile rings, half-resolution pixels.
const RADII: [i32; 10] = [0, 1, 2, 3, 4, 6, 8, 11, 15, 20];
/// Half-size of the box whose mean P is the background of C, half pixels.
const BG_BOX: i32 = 61;
/// Margin added around a window so the rings and the background see tissue.
pub const MARGIN_PX: i32 = 64;
/// A channel at or above this level is clipped. A pixel whose green or blue
/// is clipped has an unknown colour (a highlight, a white core) and is left
/// out of the colour of a ring; one with only red clipped stays in: its red
/// gain is then a lower bound, so the ring's red share is, if anything,
/// underestimated.
const CLIPPED: u8 = 250;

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
    pub logit: f64,
}

/// A stage-2 candidate: region of P on the half image.
#[derive(Debug, Clone)]
pub struct Candidate {
    /// Region centroid, full-resolution pixels of the whole frame.
    pub u: f64,
    pub v: f64,
    /// Equivalent radius of the half-image region, full-resolution pixels.
    pub radius: f64,
    /// Peak P and tissue P.
    pub peak: f64,
    pub tissue: f64,
    pub features: [f64; STAGE2],
    pub logit: f64,
}

/// The half-resolution image of a window and the candidates found in it.
#[derive(Default)]
pub struct SpotSearch {
    half: Mat,
    p: Mat,
    bg: Mat,
    b3: Mat,
    c: Vec<i16>,
    mark: Vec<u32>,
    stack: Vec<(i32, i32)>,
    stamp: u32,
    /// Offset of the half image in the frame (full pixels) and its size.
    origin: (i32, i32),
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
    /// Halves the `crop` of the continuous BGR frame `bgr` and computes P,
    /// its background and contrast. Returns false when the crop is too small.
    pub fn prepare(&mut self, bgr: &Mat, crop: Rect, w: &Weights) -> opencv::Result<bool> {
        if crop.width < 8 || crop.height < 8 {
            return Ok(false);
        }
        let view = Mat::roi(bgr, crop)?;
        imgproc::pyr_down(
            &view,
            &mut self.half,
            Size::new((crop.width + 1) / 2, (crop.height + 1) / 2),
            opencv::core::BORDER_DEFAULT,
        )?;
        self.origin = (crop.x, crop.y);
        let (hw, hh) = (self.half.cols(), self.half.rows());
        if self.p.rows() != hh || self.p.cols() != hw {
            self.p = Mat::new_rows_cols_with_default(
                hh,
                hw,
                opencv::core::CV_8UC1,
                opencv::core::Scalar::all(0.0),
            )?;
        }
        {
            let src = self.half.data_bytes()?;
            let dst = self.p.data_bytes_mut()?;
            for (d, px) in dst.iter_mut().zip(src.chunks_exact(3)) {
                *d = w.level(px);
            }
        }
        imgproc::blur(
            &self.p,
            &mut self.bg,
            Size::new(BG_BOX, BG_BOX),
            opencv::core::Point::new(-1, -1),
            opencv::core::BORDER_DEFAULT,
        )?;
        imgproc::blur(
            &self.p,
            &mut self.b3,
            Size::new(3, 3),
            opencv::core::Point::new(-1, -1),
            opencv::core::BORDER_DEFAULT,
        )?;
        let (b3, bg) = (self.b3.data_bytes()?, self.bg.data_bytes()?);
        self.c.clear();
        self.c.extend(
            b3.iter()
                .zip(bg)
                .map(|(&a, &b)| i16::from(a) - i16::from(b)),
        );
        Ok(true)
    }

    /// Size of the half image.
    fn size(&self) -> (i32, i32) {
        (self.half.cols(), self.half.rows())
    }

    /// Local maxima of C (5 x 5, plateaus counted once) with C >=
    /// `contrast` whose full-resolution position lies in `roi`, with their
    /// stage-1 features and score, strongest C first.
    pub fn peaks(&self, roi: Rect, contrast: i16, model: &Model<STAGE1>) -> Vec<Peak> {
        let (hw, hh) = self.size();
        let (ox, oy) = self.origin;
        let x0 = ((roi.x - ox) / 2).clamp(0, hw);
        let y0 = ((roi.y - oy) / 2).clamp(0, hh);
        let x1 = ((roi.x + roi.width - ox + 1) / 2).clamp(0, hw);
        let y1 = ((roi.y + roi.height - oy + 1) / 2).clamp(0, hh);
        let c = &self.c;
        let mut maxima: Vec<(i16, i32, i32)> = Vec::new();
        for y in y0..y1 {
            let row = &c[(y * hw) as usize..][..hw as usize];
            for x in x0..x1 {
                let v = row[x as usize];
                if v < contrast {
                    continue;
                }
                let mut is_max = true;
                'n: for ny in (y - 2).max(0)..=(y + 2).min(hh - 1) {
                    for nx in (x - 2).max(0)..=(x + 2).min(hw - 1) {
                        let n = c[(ny * hw + nx) as usize];
                        // Ties: the first pixel of a plateau in scan order.
                        let before = (ny, nx) < (y, x);
                        if n > v || (n == v && before) {
                            is_max = false;
                            break 'n;
                        }
                    }
                }
                if is_max {
                    maxima.push((v, x, y));
                }
            }
        }
        maxima.sort_by_key(|&(v, x, y)| (std::cmp::Reverse(v), y, x));
        maxima.truncate(MAX_MAXIMA);
        let p = self.p.data_bytes().unwrap_or(&[]);
        let bgr = self.half.data_bytes().unwrap_or(&[]);
        maxima
            .into_iter()
            .filter_map(|(cv, x, y)| {
                let (features, tissue) = self.stage1(p, bgr, x, y, f64::from(cv))?;
                Some(Peak {
                    x,
                    y,
                    features,
                    tissue,
                    logit: model.logit(&features),
                })
            })
            .collect()
    }

    fn stage1(&self, p: &[u8], bgr: &[u8], x: i32, y: i32, c: f64) -> Option<([f64; STAGE1], f64)> {
        let (hw, hh) = self.size();
        let lin = &*LINEAR;
        let n = RADII.len();
        let mut prof = [0.0f64; 10];
        let mut sd = [0.0f64; 10];
        let mut col: [Option<[f64; 3]>; 10] = [None; 10];
        for (k, ring) in RINGS.iter().enumerate() {
            let (mut s, mut s2) = (0.0, 0.0);
            let (mut cs, mut cn) = ([0.0f64; 3], 0u32);
            for &(dx, dy) in ring {
                let (px, py) = ((x + dx).clamp(0, hw - 1), (y + dy).clamp(0, hh - 1));
                let i = (py * hw + px) as usize;
                let v = f64::from(p[i]);
                s += v;
                s2 += v * v;
                let q = &bgr[i * 3..i * 3 + 3];
                if q[0].max(q[1]) < CLIPPED {
                    cn += 1;
                    for ch in 0..3 {
                        cs[ch] += f64::from(lin[usize::from(q[ch])]);
                    }
                }
            }
            let m = ring.len() as f64;
            prof[k] = s / m;
            sd[k] = (s2 / m - prof[k] * prof[k]).max(0.0).sqrt();
            if cn >= 2 {
                col[k] = Some(cs.map(|v| v / f64::from(cn)));
            }
        }
        let tissue_p = 0.5 * (prof[n - 1] + prof[n - 2]);
        let outer: Vec<[f64; 3]> = col[n - 2..].iter().flatten().copied().collect();
        if outer.is_empty() {
            return None;
        }
        let tcol: [f64; 3] =
            std::array::from_fn(|ch| outer.iter().map(|c| c[ch]).sum::<f64>() / outer.len() as f64);
        let pk = f64::from(p[(y * hw + x) as usize]);
        let dp = pk - tissue_p;
        if dp <= 1.0 {
            return None;
        }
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
        let aniso = sd[k] / dp.max(1.0);
        let red = |j: usize| -> f64 {
            match col[j] {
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
            ],
            tissue_p,
        ))
    }

    /// Stage 2 for one peak: the region of P above half-way between its
    /// peak and the tissue, and its features; `None` when the region is
    /// empty or the tissue ring holds no pixel.
    pub fn stage2(
        &mut self,
        peak: &Peak,
        gradient_threshold: i32,
        model: &Model<STAGE2>,
    ) -> Option<Candidate> {
        let (hw, hh) = self.size();
        let p = self.p.data_bytes().ok()?;
        let bgr = self.half.data_bytes().ok()?;
        let lin = &*LINEAR;
        // The brightest pixel next to the maximum of C seeds the region.
        let (mut sx, mut sy, mut pk) = (peak.x, peak.y, 0u8);
        for y in (peak.y - 1).max(0)..=(peak.y + 1).min(hh - 1) {
            for x in (peak.x - 1).max(0)..=(peak.x + 1).min(hw - 1) {
                let v = p[(y * hw + x) as usize];
                if v > pk {
                    (sx, sy, pk) = (x, y, v);
                }
            }
        }
        let pkf = f64::from(pk);
        let level = (0.5 * (pkf + peak.tissue)).min(220.0);
        let level = level.ceil().clamp(0.0, 255.0) as u8;
        // Flood fill (8-connected) within +-40 half pixels.
        const REACH: i32 = 40;
        let (wx0, wy0) = ((sx - REACH).max(0), (sy - REACH).max(0));
        let (wx1, wy1) = ((sx + REACH + 1).min(hw), (sy + REACH + 1).min(hh));
        let ww = wx1 - wx0;
        self.mark.resize((hw * hh) as usize, 0);
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.mark.iter_mut().for_each(|m| *m = 0);
            self.stamp = 1;
        }
        let stamp = self.stamp;
        let mark = &mut self.mark;
        self.stack.clear();
        self.stack.push((sx, sy));
        mark[(sy * hw + sx) as usize] = stamp;
        let (mut n, mut mx, mut my, mut mxx, mut myy, mut mxy) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let (mut bx0, mut by0, mut bx1, mut by1) = (sx, sy, sx, sy);
        let mut sat = 0u32;
        while let Some((x, y)) = self.stack.pop() {
            let (fx, fy) = (f64::from(x), f64::from(y));
            n += 1.0;
            mx += fx;
            my += fy;
            mxx += fx * fx;
            myy += fy * fy;
            mxy += fx * fy;
            (bx0, by0, bx1, by1) = (bx0.min(x), by0.min(y), bx1.max(x), by1.max(y));
            sat += u32::from(bgr[((y * hw + x) * 3 + 2) as usize] >= CLIPPED);
            for ny in (y - 1).max(wy0)..=(y + 1).min(wy1 - 1) {
                for nx in (x - 1).max(wx0)..=(x + 1).min(wx0 + ww - 1) {
                    let i = (ny * hw + nx) as usize;
                    if mark[i] != stamp && p[i] >= level {
                        mark[i] = stamp;
                        self.stack.push((nx, ny));
                    }
                }
            }
        }
        let (cx, cy) = (mx / n, my / n);
        let (vxx, vyy, vxy) = (
            mxx / n - cx * cx + 0.08,
            myy / n - cy * cy + 0.08,
            mxy / n - cx * cy,
        );
        let elong = if n >= 3.0 {
            let tr = vxx + vyy;
            let det = (vxx * vyy - vxy * vxy).max(1e-9);
            let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
            ((tr / 2.0 + disc) / (tr / 2.0 - disc).max(1e-9)).sqrt()
        } else {
            1.0
        };
        let (bw, bh) = (bx1 - bx0 + 1, by1 - by0 + 1);
        let fill = n / f64::from(bw * bh);
        let r = (n / std::f64::consts::PI).sqrt();
        let r0 = r.max(1.0);
        // Rings around the centroid: halo 1 [r0, 2 r0 + 1), halo 2
        // [2 r0 + 1, 3 r0 + 2), tissue [3 r0 + 2, 4.5 r0 + 4).
        let outer = 4.5 * r0 + 4.0;
        let reach = outer.ceil() as i32;
        let (rx0, ry0) = (((cx as i32) - reach).max(0), ((cy as i32) - reach).max(0));
        let (rx1, ry1) = (
            ((cx as i32) + reach + 1).min(hw),
            ((cy as i32) + reach + 1).min(hh),
        );
        // Tissue: sampled with a stride for about 200 samples, median per channel.
        let area = f64::from((rx1 - rx0) * (ry1 - ry0));
        let step = ((area / 400.0).sqrt().floor() as i32).max(1);
        let (t_in, t_out) = ((3.0 * r0 + 2.0).powi(2), outer * outer);
        let mut tis: [Vec<f32>; 3] = Default::default();
        let mut tis_p: Vec<u8> = Vec::new();
        for y in (ry0..ry1).step_by(step as usize) {
            for x in (rx0..rx1).step_by(step as usize) {
                let d2 = (f64::from(x) - cx).powi(2) + (f64::from(y) - cy).powi(2);
                let i = (y * hw + x) as usize;
                if d2 < t_in || d2 >= t_out || mark[i] == stamp {
                    continue;
                }
                tis_p.push(p[i]);
                let q = &bgr[i * 3..i * 3 + 3];
                for ch in 0..3 {
                    tis[ch].push(lin[usize::from(q[ch])]);
                }
            }
        }
        if tis_p.len() < 8 {
            return None;
        }
        let median_f = |v: &mut Vec<f32>| -> f64 {
            let mid = v.len() / 2;
            f64::from(*v.select_nth_unstable_by(mid, f32::total_cmp).1)
        };
        let tcol = [
            median_f(&mut tis[0]),
            median_f(&mut tis[1]),
            median_f(&mut tis[2]),
        ];
        let tp = {
            let mid = tis_p.len() / 2;
            f64::from(*tis_p.select_nth_unstable(mid).1)
        };
        let ring = |a: f64, b: f64| -> (f64, f64, f64) {
            let (a2, b2) = (a * a, b * b);
            let (mut ps, mut pn) = (0.0, 0u32);
            let (mut cs, mut cn) = ([0.0f64; 3], 0u32);
            for y in ry0..ry1 {
                for x in rx0..rx1 {
                    let d2 = (f64::from(x) - cx).powi(2) + (f64::from(y) - cy).powi(2);
                    let i = (y * hw + x) as usize;
                    if d2 < a2 || d2 >= b2 || mark[i] == stamp {
                        continue;
                    }
                    ps += f64::from(p[i]);
                    pn += 1;
                    let q = &bgr[i * 3..i * 3 + 3];
                    if q[0].max(q[1]) < CLIPPED {
                        cn += 1;
                        for ch in 0..3 {
                            cs[ch] += f64::from(lin[usize::from(q[ch])]);
                        }
                    }
                }
            }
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
        let (rr1, rg1, glow1) = ring(r0, 2.0 * r0 + 1.0);
        let (rr2, rg2, glow2) = ring(2.0 * r0 + 1.0, 3.0 * r0 + 2.0);
        let bbox = Rect::new(bx0, by0, bw, bh);
        let grad =
            super::intensity_gradient::mean_gradient(bgr, hw, hh, bbox, gradient_threshold) / 255.0;
        let tred = tcol[2] / (tcol[0] + tcol[1] + tcol[2] + 1e-4);
        let features = [
            peak.logit,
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
        ];
        let (ox, oy) = self.origin;
        Some(Candidate {
            u: f64::from(ox) + 2.0 * cx + 0.5,
            v: f64::from(oy) + 2.0 * cy + 0.5,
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

// stage 1: 129302 samples, 458 positive; stage 2: 4676 samples, 341 positive
// stage 1: 187535 samples, 1367 positive; stage 2: 12480 samples, 1219 positive
// stage 1: 305331 samples, 3172 positive; stage 2: 28097 samples, 2971 positive
// stage 1: 305956 samples, 3188 positive; stage 2: 28098 samples, 3142 positive
/// Stage-1 model, fitted on the tune corpus ([`super::spot_fit`]).
pub const STAGE1_MODEL: Model<13> = Model {
    lo: [
        1.500000e1,
        5.625000e0,
        1.000000e0,
        -8.327759e-1,
        -8.560000e-1,
        4.270014e-2,
        -6.409812e-1,
        -8.565670e-1,
        0.000000e0,
        1.541895e-1,
        2.215625e1,
        4.561404e-2,
        0.000000e0,
    ],
    hi: [
        1.760000e2,
        1.988750e2,
        1.500000e1,
        5.668524e-1,
        5.305164e-1,
        1.790832e0,
        9.328465e-1,
        9.148855e-1,
        1.000000e0,
        8.936328e-1,
        2.315625e2,
        1.000000e0,
        1.000000e0,
    ],
    mean: [
        3.612298e1,
        3.944076e1,
        8.199427e0,
        -5.933414e-2,
        -7.198886e-2,
        5.897482e-1,
        4.871224e-1,
        3.284184e-1,
        1.363399e-1,
        5.687872e-1,
        1.280342e2,
        3.326410e-1,
        9.647171e-1,
    ],
    sd: [
        3.143236e1,
        3.832463e1,
        4.597128e0,
        2.052381e-1,
        1.898956e-1,
        3.219800e-1,
        2.408225e-1,
        4.305981e-1,
        3.431491e-1,
        1.674012e-1,
        4.093511e1,
        2.914221e-1,
        1.844938e-1,
    ],
    w: [
        4.829823e-1,
        -2.251033e-2,
        4.622364e-2,
        -1.843349e-1,
        3.181640e-2,
        -1.308836e0,
        2.003553e0,
        5.145230e-2,
        3.541113e-1,
        -2.961737e-1,
        5.243811e-1,
        7.946120e-1,
        -1.477419e-2,
    ],
    b: -7.526316e0,
};
/// Stage-2 model, fitted on the tune corpus ([`super::spot_fit`]).
pub const STAGE2_MODEL: Model<16> = Model {
    lo: [
        -8.433479e0,
        -4.000000e0,
        9.772050e-1,
        1.000000e0,
        2.115385e-1,
        0.000000e0,
        -8.647692e-1,
        -8.976454e-1,
        -4.264224e-1,
        -3.767684e-1,
        -2.795423e1,
        -1.725176e1,
        0.000000e0,
        1.956966e-1,
        2.100000e1,
        -4.545455e-2,
    ],
    hi: [
        2.058560e0,
        2.240000e2,
        3.469193e1,
        7.535617e0,
        1.000000e0,
        1.000000e0,
        9.521736e-1,
        9.396007e-1,
        1.203889e0,
        6.032810e-1,
        7.263170e-1,
        5.389370e-1,
        1.000000e0,
        9.466876e-1,
        2.270000e2,
        1.000000e0,
    ],
    mean: [
        -3.888541e0,
        9.839893e1,
        6.593697e0,
        1.442939e0,
        7.330436e-1,
        2.468501e-1,
        3.274096e-1,
        1.205756e-1,
        7.625926e-2,
        9.031907e-3,
        -2.847889e-1,
        -1.995657e-1,
        6.924053e-1,
        5.900951e-1,
        1.252628e2,
        7.491064e-1,
    ],
    sd: [
        2.189378e0,
        5.617717e1,
        7.654558e0,
        8.190705e-1,
        1.663581e-1,
        3.051576e-1,
        3.876730e-1,
        5.553530e-1,
        2.041059e-1,
        9.256743e-2,
        2.710604e0,
        1.620192e0,
        4.113556e-1,
        1.330383e-1,
        4.099595e1,
        3.284043e-1,
    ],
    w: [
        1.829755e0,
        -1.210612e0,
        -3.742078e-1,
        -5.785860e-1,
        4.625018e-1,
        9.603386e-1,
        3.096516e-1,
        1.414458e-1,
        1.522110e0,
        -7.818409e-1,
        -1.735618e-1,
        6.505890e-1,
        1.500441e-1,
        -3.248505e-1,
        -5.837195e-2,
        -9.603361e-1,
    ],
    b: -4.573529e0,
};
