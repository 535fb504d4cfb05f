//! The 2x3 image Jacobian (pixels per motor radian): Broyden's update
//! (Eq. 18), its condition number (Eq. 20) and its ellipse for display.
//!
//! Everything here works on the 2x2 Gram matrix `J J^T`, whose eigenvalues
//! are the squared singular values of `J`. That keeps the hot path of the PSO
//! (hundreds of condition numbers per control step) free of SVDs.

use nalgebra::{Matrix2, Matrix2x3, Vector2};

use crate::units::JointVector;

/// The image Jacobian: marker pixels per motor radian, one column per joint.
pub type Jacobian = Matrix2x3<f64>;

/// A pixel position or displacement on the image plane (u right, v down).
pub type Pixel = Vector2<f64>;

/// Singular values `(sigma_max, sigma_min)` of a 2x3 matrix.
pub fn singular_values(j: &Jacobian) -> (f64, f64) {
    let (hi, lo) = sym2_eigenvalues(&(j * j.transpose()));
    (hi.max(0.0).sqrt(), lo.max(0.0).sqrt())
}

/// Condition number h = sigma_max / sigma_min (Eq. 20); infinite when the
/// Jacobian has lost rank, and for a zero matrix.
pub fn cond(j: &Jacobian) -> f64 {
    cond_of_gram(&(j * j.transpose()))
}

/// Condition number from the Gram matrix `G = J J^T`: sqrt(l_max / l_min).
pub fn cond_of_gram(g: &Matrix2<f64>) -> f64 {
    let (hi, lo) = sym2_eigenvalues(g);
    if !(hi.is_finite() && lo.is_finite()) || hi <= 0.0 {
        return f64::INFINITY;
    }
    if lo <= hi * 1e-30 {
        return f64::INFINITY;
    }
    (hi / lo).sqrt()
}

/// Eigenvalues `(max, min)` of a symmetric 2x2 matrix, closed form.
fn sym2_eigenvalues(g: &Matrix2<f64>) -> (f64, f64) {
    let a = g[(0, 0)];
    let d = g[(1, 1)];
    let b = 0.5 * (g[(0, 1)] + g[(1, 0)]);
    let mean = 0.5 * (a + d);
    let r = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    // The smaller root via the determinant avoids cancellation when the
    // matrix is nearly singular (the very case we care about).
    let hi = mean + r;
    let det = a * d - b * b;
    let lo = if hi > 0.0 { det / hi } else { mean - r };
    (hi, lo)
}

/// The Broyden correction direction of Eq. 18 without the rate:
/// `B = (dx - J dq) dq^T / (dq^T dq)`, so that `J' = J + kappa * B`.
pub fn broyden_direction(j: &Jacobian, dq: &JointVector, dx: &Pixel) -> Jacobian {
    let n2 = dq.norm_squared();
    if n2 <= 0.0 || !n2.is_finite() {
        return Jacobian::zeros();
    }
    (dx - j * dq) * dq.transpose() / n2
}

/// Broyden's rank-one update (Eq. 18) with rate `kappa`. With `kappa = 1`
/// the result satisfies the secant condition `J' dq = dx` exactly.
pub fn broyden_update(j: &Jacobian, dq: &JointVector, dx: &Pixel, kappa: f64) -> Jacobian {
    j + broyden_direction(j, dq, dx) * kappa
}

/// Why a Broyden update was skipped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SkipReason {
    /// |dq| below `servo.min_dq_rad`: the secant would divide by ~0.
    TinyStep,
    /// The marker moved less than `servo.noise_floor_px`: the "motion" is
    /// detection noise, and fitting it would corrupt the estimate.
    BelowNoiseFloor,
}

/// Whether an update from motion `(dq, dx)` is worth making. Both guards
/// protect the estimate from dividing noise by nearly nothing.
pub fn update_guard(
    dq: &JointVector,
    dx: &Pixel,
    min_dq_rad: f64,
    noise_floor_px: f64,
) -> Result<(), SkipReason> {
    if dq.norm() < min_dq_rad.max(f64::MIN_POSITIVE) {
        Err(SkipReason::TinyStep)
    } else if dx.norm() < noise_floor_px {
        Err(SkipReason::BelowNoiseFloor)
    } else {
        Ok(())
    }
}

/// The Jacobian ellipse (the image of the unit ball of motor increments):
/// semi-axes sigma_max and sigma_min along the left singular vectors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipse {
    /// Semi-major axis, pixels per motor radian.
    pub major: f64,
    /// Semi-minor axis, pixels per motor radian.
    pub minor: f64,
    /// Angle of the major axis from +u towards +v, radians in (-pi/2, pi/2].
    pub angle_rad: f64,
}

/// The ellipse of `j` for display (Figs. 8-9, 12).
pub fn ellipse(j: &Jacobian) -> Ellipse {
    let g = j * j.transpose();
    let (hi, lo) = sym2_eigenvalues(&g);
    let a = g[(0, 0)];
    let d = g[(1, 1)];
    let b = g[(0, 1)];
    let angle_rad = 0.5 * (2.0 * b).atan2(a - d);
    Ellipse {
        major: hi.max(0.0).sqrt(),
        minor: lo.max(0.0).sqrt(),
        angle_rad,
    }
}

/// Minimum-norm pseudo-inverse `J^T (J J^T)^-1`; falls back to nalgebra's
/// SVD pseudo-inverse when `J J^T` is (numerically) singular, and to zero
/// when even that fails, so a degenerate estimate yields no motion rather
/// than a NaN command.
pub fn pseudo_inverse(j: &Jacobian) -> nalgebra::Matrix3x2<f64> {
    let g = j * j.transpose();
    let scale = g.abs().max();
    if scale > 0.0 {
        let det = g.determinant();
        if det.abs() > 1e-12 * scale * scale
            && let Some(inv) = g.try_inverse()
        {
            return j.transpose() * inv;
        }
    }
    j.pseudo_inverse(1e-9)
        .unwrap_or_else(|_| nalgebra::Matrix3x2::zeros())
}

/// Jacobian from the row-major six numbers of a [`crate::trace::StepRecord`].
pub fn from_row_major(v: [f64; 6]) -> Jacobian {
    Jacobian::new(v[0], v[1], v[2], v[3], v[4], v[5])
}

/// The row-major six numbers of a Jacobian, as a step record stores them.
pub fn to_row_major(j: &Jacobian) -> [f64; 6] {
    [
        j[(0, 0)],
        j[(0, 1)],
        j[(0, 2)],
        j[(1, 0)],
        j[(1, 1)],
        j[(1, 2)],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cond_matches_svd() {
        let j = Jacobian::new(3.0, -1.0, 0.5, 0.2, 2.0, -4.0);
        let svd = j.svd(false, false);
        let s = svd.singular_values;
        let want = s.max() / s.min();
        assert!((cond(&j) - want).abs() < 1e-9 * want);
        let (hi, lo) = singular_values(&j);
        assert!((hi - s.max()).abs() < 1e-9 && (lo - s.min()).abs() < 1e-9);
    }

    #[test]
    fn rank_deficient_is_infinite() {
        let j = Jacobian::new(1.0, 2.0, 3.0, 2.0, 4.0, 6.0);
        assert!(cond(&j) > 1e7);
        assert!(cond(&Jacobian::zeros()).is_infinite());
    }

    #[test]
    fn ellipse_of_diagonal() {
        let j = Jacobian::new(0.0, 0.0, 1.0, 0.0, 5.0, 0.0);
        let e = ellipse(&j);
        assert!((e.major - 5.0).abs() < 1e-12 && (e.minor - 1.0).abs() < 1e-12);
        assert!((e.angle_rad.abs() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn pinv_is_right_inverse() {
        let j = Jacobian::new(3.0, -1.0, 0.5, 0.2, 2.0, -4.0);
        let p = pseudo_inverse(&j);
        assert!((j * p - Matrix2::identity()).norm() < 1e-12);
    }
}
