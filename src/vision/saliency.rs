//! What MR and BD share: the frame-to-marker pipeline ([`SaliencyPipeline`]),
//! a small sparse symmetric solver for their linear
//! systems, and the paper's post-processing of a saliency map into a marker
//! (threshold, remove tiny regions, fill holes, contour, centroid by Eq. 2).

use anyhow::Result;
use opencv::core::{CV_8UC1, Mat, Point, Rect, Scalar, Vector};
use opencv::imgproc;
use opencv::prelude::*;

use super::Marker;
use super::frame::to_bgr8;
use super::superpixels::{Superpixels, segment};
use crate::config::DetectorConfig;

/// Relative residual at which conjugate gradients stop: the solutions are
/// normalised to 0..1 and thresholded at tenths, so 1e-5 is ample.
const TOLERANCE: f64 = 1e-5;

/// A symmetric matrix as a diagonal plus the off-diagonal entries of each row
/// in compressed rows (one flat array: the solver's matrix-vector product is
/// the inner loop of MR and BD, and a vector per row costs a pointer chase
/// per row and scatters the entries in memory).
#[derive(Debug, Clone, Default)]
pub struct SparseSym {
    pub diag: Vec<f64>,
    start: Vec<usize>,
    col: Vec<u32>,
    val: Vec<f64>,
}

impl SparseSym {
    /// An empty matrix with room for `n` rows; add them with [`Self::push_row`].
    pub fn with_rows(n: usize) -> Self {
        let mut start = Vec::with_capacity(n + 1);
        start.push(0);
        Self {
            diag: Vec::with_capacity(n),
            start,
            col: Vec::new(),
            val: Vec::new(),
        }
    }

    /// Appends the next row: its diagonal and its off-diagonal (column, value)
    /// entries. The caller keeps the matrix symmetric.
    pub fn push_row(&mut self, diag: f64, off: impl IntoIterator<Item = (usize, f64)>) {
        self.diag.push(diag);
        for (j, v) in off {
            self.col.push(j as u32);
            self.val.push(v);
        }
        self.start.push(self.col.len());
    }

    pub fn len(&self) -> usize {
        self.diag.len()
    }

    pub fn is_empty(&self) -> bool {
        self.diag.is_empty()
    }

    /// `out = A x` for K right-hand sides at once.
    fn mul<const K: usize>(&self, x: &[[f64; K]], out: &mut [[f64; K]]) {
        for (i, o) in out.iter_mut().enumerate() {
            let mut s = x[i].map(|v| self.diag[i] * v);
            let (a, b) = (self.start[i], self.start[i + 1]);
            for (&j, &w) in self.col[a..b].iter().zip(&self.val[a..b]) {
                let xj = &x[j as usize];
                for k in 0..K {
                    s[k] += w * xj[k];
                }
            }
            *o = s;
        }
    }

    /// Solves `A x = b` for a symmetric positive definite A by conjugate
    /// gradients with a Jacobi preconditioner (both systems here are
    /// diagonally dominant, so this converges in tens of iterations).
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        let b: Vec<[f64; 1]> = b.iter().map(|&v| [v]).collect();
        self.solve_many(&b).into_iter().map(|[v]| v).collect()
    }

    /// Solves `A x_k = b_k` for K right-hand sides: K independent Jacobi-
    /// preconditioned conjugate-gradient runs in lockstep, sharing each pass
    /// over the matrix (MR's four side queries use the same matrix). A run
    /// that has converged stops updating; the loop ends when all have.
    pub fn solve_many<const K: usize>(&self, b: &[[f64; K]]) -> Vec<[f64; K]> {
        let n = b.len().min(self.len());
        let dot = |u: &[[f64; K]], v: &[[f64; K]]| {
            let mut s = [0.0; K];
            for (a, c) in u.iter().zip(v) {
                for k in 0..K {
                    s[k] += a[k] * c[k];
                }
            }
            s
        };
        let inv: Vec<f64> = self.diag.iter().map(|d| 1.0 / d.max(1e-12)).collect();
        let mut x = vec![[0.0; K]; n];
        let mut r = b[..n].to_vec();
        let mut z: Vec<[f64; K]> = r.iter().zip(&inv).map(|(r, m)| r.map(|v| v * m)).collect();
        let mut p = z.clone();
        let mut ap = vec![[0.0; K]; n];
        let mut rz = dot(&r, &z);
        let norm_b = dot(&r, &r).map(|v| v.sqrt().max(1e-30));
        let mut done = [false; K];
        for _ in 0..(4 * n).max(50) {
            self.mul(&p, &mut ap);
            let pap = dot(&p, &ap);
            let mut alpha = [0.0; K];
            for k in 0..K {
                if pap[k].abs() < 1e-300 {
                    done[k] = true;
                }
                alpha[k] = if done[k] { 0.0 } else { rz[k] / pap[k] };
            }
            for i in 0..n {
                for k in 0..K {
                    x[i][k] += alpha[k] * p[i][k];
                    r[i][k] -= alpha[k] * ap[i][k];
                }
            }
            let rr = dot(&r, &r);
            for k in 0..K {
                done[k] |= rr[k].sqrt() < TOLERANCE * norm_b[k];
            }
            if done.iter().all(|&d| d) {
                break;
            }
            for i in 0..n {
                z[i] = r[i].map(|v| v * inv[i]);
            }
            let rz_new = dot(&r, &z);
            let mut beta = [0.0; K];
            for k in 0..K {
                beta[k] = if done[k] { 0.0 } else { rz_new[k] / rz[k] };
            }
            rz = rz_new;
            for i in 0..n {
                for k in 0..K {
                    p[i][k] = z[i][k] + beta[k] * p[i][k];
                }
            }
        }
        x
    }
}

/// Rescales to 0..1 (a constant vector becomes all zeros).
pub fn normalise(v: &mut [f64]) {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = hi - lo;
    for x in v.iter_mut() {
        *x = if span > 1e-12 { (*x - lo) / span } else { 0.0 };
    }
}

/// Turns per-superpixel saliency (0..1) into the marker, as the paper's
/// Sec. III.A: threshold at `threshold` of the maximum, drop regions smaller
/// than `min_area` pixels of the shrunk frame, fill holes, take the outer
/// contours (OpenCV's border following stands in for the Sobel edge step:
/// both give the boundary of the binary regions), and report the region with
/// the largest total saliency, its centroid by moments, scaled back by
/// `factor` to full-frame pixels.
pub fn marker_from_saliency(
    sp: &Superpixels,
    saliency: &[f64],
    threshold: f64,
    min_area: f64,
    factor: u32,
) -> Result<Option<Marker>> {
    let (w, h) = (sp.width as i32, sp.height as i32);
    let peak = saliency.iter().copied().fold(0.0, f64::max);
    if peak <= 0.0 {
        return Ok(None);
    }
    let cut = threshold * peak;
    let mut mask = Mat::new_rows_cols_with_default(h, w, CV_8UC1, Scalar::all(0.0))?;
    {
        let m = mask.data_bytes_mut()?;
        for (px, &l) in m.iter_mut().zip(&sp.labels) {
            *px = if saliency[l] >= cut { 255 } else { 0 };
        }
    }
    let mut contours = Vector::<Vector<Point>>::new();
    imgproc::find_contours(
        &mask,
        &mut contours,
        imgproc::RETR_EXTERNAL,
        imgproc::CHAIN_APPROX_NONE,
        Point::new(0, 0),
    )?;
    let f = f64::from(factor.max(1));
    let mut best: Option<(f64, Marker)> = None;
    // One canvas for all contours, cleared as each contour's pixels are
    // counted: a fresh frame-sized Mat per contour cost O(contours x pixels)
    // on noisy frames.
    let mut filled = Mat::new_rows_cols_with_default(h, w, CV_8UC1, Scalar::all(0.0))?;
    for (k, c) in contours.iter().enumerate() {
        let rect = imgproc::bounding_rect(&c)?;
        // Filling the contour fills its holes.
        imgproc::draw_contours(
            &mut filled,
            &contours,
            k as i32,
            Scalar::all(255.0),
            -1,
            imgproc::LINE_8,
            &opencv::core::no_array(),
            0,
            Point::new(0, 0),
        )?;
        let (mut m00, mut m10, mut m01, mut total) = (0.0, 0.0, 0.0, 0.0);
        {
            let bytes = filled.data_bytes_mut()?;
            for y in rect.y..rect.y + rect.height {
                for x in rect.x..rect.x + rect.width {
                    let i = (y * w + x) as usize;
                    if bytes[i] != 0 {
                        bytes[i] = 0;
                        m00 += 1.0;
                        m10 += f64::from(x);
                        m01 += f64::from(y);
                        total += saliency[sp.labels[i]];
                    }
                }
            }
        }
        if m00 < min_area.max(1.0) {
            continue;
        }
        if best.as_ref().is_some_and(|(t, _)| *t >= total) {
            continue;
        }
        let up = |v: f64| (v + 0.5) * f - 0.5;
        let scale = |p: Point| {
            Point::new(
                up(f64::from(p.x)).round() as i32,
                up(f64::from(p.y)).round() as i32,
            )
        };
        let fi = factor.max(1) as i32;
        best = Some((
            total,
            Marker {
                u: up(m10 / m00),
                v: up(m01 / m00),
                area: m00 * f * f,
                bbox: Rect::new(rect.x * fi, rect.y * fi, rect.width * fi, rect.height * fi),
                contour: c.iter().map(scale).collect(),
                score: total / m00,
            },
        ));
    }
    Ok(best.map(|(_, m)| m))
}

/// The settings and the frame-to-marker pipeline shared by MR and BD; they
/// differ only in how they score the superpixels.
pub struct SaliencyPipeline {
    downsample: u32,
    region: u32,
    threshold: f64,
    min_area_px: f64,
}

impl SaliencyPipeline {
    pub fn new(c: &DetectorConfig) -> Self {
        Self {
            downsample: c.saliency_downsample,
            region: c.superpixel_size_px,
            threshold: c.saliency_threshold,
            min_area_px: c.min_area_px,
        }
    }

    /// Shrink, segment into superpixels, score them with `saliency`, then
    /// the paper's post-processing ([`marker_from_saliency`]).
    pub fn detect(
        &self,
        frame: &Mat,
        saliency: impl Fn(&Superpixels) -> Vec<f64>,
    ) -> Result<Option<Marker>> {
        let Some(bgr) = to_bgr8(frame)? else {
            return Ok(None);
        };
        // Large frames are shrunk more than `downsample` (see
        // superpixels::MAX_SUPERPIXELS): the plan says by how much.
        let Some((plan, sp)) = segment(&bgr, self.downsample, self.region)? else {
            return Ok(None);
        };
        if sp.len() < 2 {
            return Ok(None);
        }
        let s = saliency(&sp);
        let f2 = f64::from(plan.factor * plan.factor);
        marker_from_saliency(&sp, &s, self.threshold, self.min_area_px / f2, plan.factor)
    }
}
