//! Is the target reachable with the tube inside the channel? A search over
//! the plant's joint space, used only to judge and report a study's draws
//! (a run whose target no configuration inside the channel reaches measures
//! nothing); no law ever sees it.
//!
//! The search is a coarse grid over the joint limits, then damped
//! Gauss-Newton on the image error from the best collision-free grid
//! points, taking only steps that keep the backbone free. Finding a
//! configuration proves reachability; not finding one is reported as
//! "unreachable" (the search is not exhaustive, so that is a judgement, not
//! a proof).

use nalgebra::{Matrix2x3, Vector2};

use crate::config::Config;
use crate::sim::Plant;
use crate::units::JointVector;

/// Grid points per joint (q1, q2, q3).
const GRID: [usize; 3] = [9, 9, 24];
/// Collision-free grid points refined by Gauss-Newton.
const SEEDS: usize = 24;
/// Gauss-Newton iterations per seed.
const ITERATIONS: usize = 30;
/// Joint-space weights of the search (mm, mm, mm per rad): a radian of
/// rotation moves the tip about as much as 20 mm of translation here.
const WEIGHT: [f64; 3] = [1.0, 1.0, 20.0];

/// A configuration that puts the marker on the target with the tube free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reachable {
    /// Joints (mm, mm, rad).
    pub q: JointVector,
    /// Image distance from the target there, pixels.
    pub error_px: f64,
}

/// Searches the joint limits of `config` for a collision-free
/// configuration whose view of the marker lies within half the target
/// radius of the target.
pub fn reachable_inside(config: &Config) -> Option<Reachable> {
    let plant = Plant::new(config);
    let target = Vector2::new(config.servo.target_px[0], config.servo.target_px[1]);
    let tolerance = 0.5 * config.servo.target_radius_px;
    let lo = config
        .motors
        .q_min_internal()
        .sup(&JointVector::new(0.0, 0.0, f64::MIN));
    let hi = config.motors.q_max_internal();
    if (0..3).any(|i| lo[i].is_nan() || hi[i].is_nan() || lo[i] > hi[i]) {
        return None;
    }
    let error = |q: &JointVector| -> Option<Vector2<f64>> {
        let v = plant.view_at(q);
        let (u, w) = v.pixel.filter(|_| v.visible)?;
        Some(Vector2::new(u, w) - target)
    };
    let mut grid: Vec<(f64, JointVector)> = Vec::new();
    for a in 0..GRID[0] {
        for b in 0..GRID[1] {
            for c in 0..GRID[2] {
                let t = [a, b, c];
                let q = JointVector::from_fn(|i, _| {
                    lo[i] + (hi[i] - lo[i]) * (t[i] as f64 + 0.5) / GRID[i] as f64
                });
                if let Some(e) = error(&q) {
                    grid.push((e.norm(), q));
                }
            }
        }
    }
    grid.sort_by(|x, y| x.0.total_cmp(&y.0));
    let clamp = |q: JointVector| q.sup(&lo).inf(&hi);
    for (_, q0) in grid
        .into_iter()
        .filter(|(_, q)| plant.is_free_at(q))
        .take(SEEDS)
    {
        let mut q = q0;
        let Some(mut e) = error(&q) else { continue };
        for _ in 0..ITERATIONS {
            if e.norm() <= tolerance {
                break;
            }
            let Some(j) = weighted_jacobian(&error, &q) else {
                break;
            };
            let Some(pinv) = j.pseudo_inverse(1e-9).ok() else {
                break;
            };
            let step_w = -(pinv * e);
            let mut scale = 1.0;
            let mut moved = false;
            for _ in 0..6 {
                let step = JointVector::from_fn(|i, _| step_w[i] * scale / WEIGHT[i]);
                let cand = clamp(q + step);
                if plant.is_free_at(&cand)
                    && let Some(ec) = error(&cand)
                    && ec.norm() < e.norm()
                {
                    q = cand;
                    e = ec;
                    moved = true;
                    break;
                }
                scale *= 0.5;
            }
            if !moved {
                break;
            }
        }
        if e.norm() <= tolerance {
            return Some(Reachable {
                q,
                error_px: e.norm(),
            });
        }
    }
    None
}

/// Forward differences of the image error per weighted joint unit.
fn weighted_jacobian(
    error: &dyn Fn(&JointVector) -> Option<Vector2<f64>>,
    q: &JointVector,
) -> Option<Matrix2x3<f64>> {
    let e0 = error(q)?;
    let mut j = Matrix2x3::zeros();
    for i in 0..3 {
        let h = 1e-3;
        let mut dq = JointVector::zeros();
        dq[i] = h / WEIGHT[i];
        let e1 = error(&(q + dq))?;
        j.set_column(i, &((e1 - e0) / h));
    }
    Some(j)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_2_target_is_reachable_in_free_space() {
        let r = reachable_inside(&Config::default());
        assert!(r.is_some_and(|r| r.error_px <= 2.5), "{r:?}");
    }
}
