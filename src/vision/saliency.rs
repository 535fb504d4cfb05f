//! What MR and BD share: a small sparse symmetric solver for their linear
//! systems, and the paper's post-processing of a saliency map into a marker
//! (threshold, remove tiny regions, fill holes, contour, centroid by Eq. 2).

use anyhow::Result;
use opencv::core::{CV_8UC1, Mat, Point, Rect, Scalar, Vector};
use opencv::imgproc;
use opencv::prelude::*;

use super::Marker;
use super::superpixels::Superpixels;

/// Relative residual at which conjugate gradients stop: the solutions are
/// normalised to 0..1 and thresholded at tenths, so 1e-5 is ample.
const TOLERANCE: f64 = 1e-5;

/// A symmetric matrix as a diagonal plus off-diagonal entries per row.
#[derive(Debug, Clone)]
pub struct SparseSym {
    pub diag: Vec<f64>,
    pub off: Vec<Vec<(usize, f64)>>,
}

impl SparseSym {
    pub fn new(n: usize) -> Self {
        Self {
            diag: vec![0.0; n],
            off: vec![Vec::new(); n],
        }
    }

    fn mul(&self, x: &[f64], out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            let mut s = self.diag[i] * x[i];
            for &(j, w) in &self.off[i] {
                s += w * x[j];
            }
            *o = s;
        }
    }

    /// Solves `A x = b` for a symmetric positive definite A by conjugate
    /// gradients with a Jacobi preconditioner (both systems here are
    /// diagonally dominant, so this converges in tens of iterations).
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        let n = b.len();
        let inv: Vec<f64> = self.diag.iter().map(|d| 1.0 / d.max(1e-12)).collect();
        let mut x = vec![0.0; n];
        let mut r = b.to_vec();
        let mut z: Vec<f64> = r.iter().zip(&inv).map(|(r, m)| r * m).collect();
        let mut p = z.clone();
        let mut ap = vec![0.0; n];
        let mut rz: f64 = r.iter().zip(&z).map(|(a, b)| a * b).sum();
        let norm_b = b.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-30);
        for _ in 0..(4 * n).max(50) {
            self.mul(&p, &mut ap);
            let pap: f64 = p.iter().zip(&ap).map(|(a, b)| a * b).sum();
            if pap.abs() < 1e-300 {
                break;
            }
            let alpha = rz / pap;
            for i in 0..n {
                x[i] += alpha * p[i];
                r[i] -= alpha * ap[i];
            }
            if r.iter().map(|v| v * v).sum::<f64>().sqrt() < TOLERANCE * norm_b {
                break;
            }
            for i in 0..n {
                z[i] = r[i] * inv[i];
            }
            let rz_new: f64 = r.iter().zip(&z).map(|(a, b)| a * b).sum();
            let beta = rz_new / rz;
            rz = rz_new;
            for i in 0..n {
                p[i] = z[i] + beta * p[i];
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
    for (k, c) in contours.iter().enumerate() {
        let rect = imgproc::bounding_rect(&c)?;
        // Filling the contour fills its holes.
        let mut filled = Mat::new_rows_cols_with_default(h, w, CV_8UC1, Scalar::all(0.0))?;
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
        let bytes = filled.data_bytes()?;
        let (mut m00, mut m10, mut m01, mut total) = (0.0, 0.0, 0.0, 0.0);
        for y in rect.y..rect.y + rect.height {
            for x in rect.x..rect.x + rect.width {
                let i = (y * w + x) as usize;
                if bytes[i] != 0 {
                    m00 += 1.0;
                    m10 += f64::from(x);
                    m01 += f64::from(y);
                    total += saliency[sp.labels[i]];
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
