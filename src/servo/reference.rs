//! The next reference point on the image (Eq. 5) and the desired marker
//! displacement (Eq. 4).
//!
//! The reference moves the marker at most `eta` pixels per step straight
//! towards the target, so one step never asks the (uncertain) Jacobian for
//! a large extrapolation.

use super::jacobian::Pixel;

/// Eq. 5: `x_m + eta (x_t - x_m) / |x_t - x_m|` when the target is farther
/// than `eta`, otherwise the target itself.
pub fn next_reference(marker: &Pixel, target: &Pixel, eta: f64) -> Pixel {
    let to_target = target - marker;
    let d = to_target.norm();
    if d > eta && d > 0.0 {
        marker + to_target * (eta / d)
    } else {
        *target
    }
}

/// Eq. 4: `dx_d = x_n - x_k`.
pub fn desired_displacement(marker: &Pixel, reference: &Pixel) -> Pixel {
    reference - marker
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn far_target_steps_eta_towards_it() {
        let r = next_reference(&Pixel::new(0.0, 0.0), &Pixel::new(30.0, 40.0), 10.0);
        assert!((r - Pixel::new(6.0, 8.0)).norm() < 1e-12);
    }

    #[test]
    fn near_target_is_the_reference() {
        let t = Pixel::new(3.0, 4.0);
        assert_eq!(next_reference(&Pixel::new(0.0, 0.0), &t, 10.0), t);
        assert_eq!(next_reference(&t, &t, 10.0), t);
    }
}
