//! Run metrics (Sec. VI), computed from the shared step rows so that study
//! runs, console run logs and `ctrvs report` agree.
//!
//! * Trajectory quality theta (Eq. 28): `|x_f - x_i| / sum_k |dx_k|` over
//!   the observed marker positions; 1 for a straight path.
//! * Distance to the reference trajectory: the reference trajectory is the
//!   sequence of reference points of Eq. 5, `x_n,k` computed at step k from
//!   the observation `x_k`; the distance of step k is `|x_k+1 - x_n,k|`, the
//!   miss between where step k aimed the marker and where it was next seen.
//!   The metric is the mean over all steps that have a next observation.
//!   (Observed positions include detection noise, as on the bench.)
//! * Average and maximum cond over the steps' Jacobians.

use serde::Serialize;

use super::FailReason;
use crate::trace::StepRecord;

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Outcome {
    Reached,
    Failed(#[serde(serialize_with = "ser_reason")] FailReason),
}

fn ser_reason<S: serde::Serializer>(r: &FailReason, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(r.key())
}

impl Outcome {
    pub fn key(self) -> &'static str {
        match self {
            Outcome::Reached => "reached",
            Outcome::Failed(r) => r.key(),
        }
    }

    pub fn reached(self) -> bool {
        self == Outcome::Reached
    }
}

/// The metrics of one run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RunMetrics {
    pub outcome: Outcome,
    /// Control steps (rows).
    pub steps: usize,
    /// Eq. 28; NaN when the marker never moved.
    pub quality: f64,
    /// Mean distance to the reference trajectory, pixels; NaN without motion.
    pub distance_px: f64,
    pub avg_cond: f64,
    pub max_cond: f64,
    /// Largest increase of the feature error between consecutive steps,
    /// pixels (the "jumps" of Fig. 8c); 0 for a monotone approach.
    pub max_error_jump_px: f64,
}

fn marker(r: &StepRecord) -> Option<(f64, f64)> {
    (r.u.is_finite() && r.v.is_finite()).then_some((r.u, r.v))
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

/// Eq. 28 over the observed markers of `rows`.
pub fn trajectory_quality(rows: &[StepRecord]) -> f64 {
    let pts: Vec<_> = rows.iter().filter_map(marker).collect();
    let (Some(first), Some(last)) = (pts.first(), pts.last()) else {
        return f64::NAN;
    };
    let path: f64 = pts.windows(2).map(|w| dist(w[0], w[1])).sum();
    if path <= 0.0 {
        return f64::NAN;
    }
    dist(*first, *last) / path
}

/// Mean `|x_k+1 - x_n,k|` (see the module doc).
pub fn reference_distance(rows: &[StepRecord]) -> f64 {
    let mut sum = 0.0;
    let mut n = 0usize;
    for w in rows.windows(2) {
        if let Some(next) = marker(&w[1])
            && w[0].ref_u.is_finite()
            && w[0].ref_v.is_finite()
            && marker(&w[0]).is_some()
        {
            sum += dist(next, (w[0].ref_u, w[0].ref_v));
            n += 1;
        }
    }
    if n == 0 { f64::NAN } else { sum / n as f64 }
}

/// Mean and maximum cond over `rows` (non-finite cond counts as the maximum
/// and is left out of the mean).
pub fn cond_stats(rows: &[StepRecord]) -> (f64, f64) {
    let finite: Vec<f64> = rows
        .iter()
        .map(|r| r.cond)
        .filter(|c| c.is_finite())
        .collect();
    let max = rows.iter().map(|r| r.cond).fold(f64::NAN, |m, c| {
        if m.is_nan() || c > m || c.is_infinite() {
            c
        } else {
            m
        }
    });
    let avg = if finite.is_empty() {
        f64::NAN
    } else {
        finite.iter().sum::<f64>() / finite.len() as f64
    };
    (avg, max)
}

/// All metrics of a run that ended with `outcome`.
pub fn run_metrics(rows: &[StepRecord], outcome: Outcome) -> RunMetrics {
    let (avg_cond, max_cond) = cond_stats(rows);
    let max_error_jump_px = rows
        .windows(2)
        .map(|w| w[1].error_px - w[0].error_px)
        .filter(|d| d.is_finite())
        .fold(0.0_f64, f64::max);
    RunMetrics {
        outcome,
        steps: rows.len(),
        quality: trajectory_quality(rows),
        distance_px: reference_distance(rows),
        avg_cond,
        max_cond,
        max_error_jump_px,
    }
}

/// Mean and sample standard deviation of the finite values (NaN, NaN when
/// there are none; sd 0 for one value).
pub fn mean_sd(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    let v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return (mean, 0.0);
    }
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(u: f64, v: f64, ru: f64, rv: f64, cond: f64) -> StepRecord {
        StepRecord {
            step: 0,
            t_s: 0.0,
            u,
            v,
            target_u: 0.0,
            target_v: 0.0,
            ref_u: ru,
            ref_v: rv,
            error_px: u.hypot(v),
            dq1: 0.0,
            dq2: 0.0,
            dq3: 0.0,
            q1: 0.0,
            q2: 0.0,
            q3: 0.0,
            j11: 0.0,
            j12: 0.0,
            j13: 0.0,
            j21: 0.0,
            j22: 0.0,
            j23: 0.0,
            cond,
            kappa: 0.0,
            pso_iterations: 0,
            detect_ms: 0.0,
        }
    }

    #[test]
    fn straight_path_has_quality_one_and_zero_distance() {
        let rows = vec![
            row(20.0, 0.0, 10.0, 0.0, 2.0),
            row(10.0, 0.0, 0.0, 0.0, 4.0),
            row(0.0, 0.0, 0.0, 0.0, 6.0),
        ];
        let m = run_metrics(&rows, Outcome::Reached);
        assert!((m.quality - 1.0).abs() < 1e-12);
        assert!(m.distance_px.abs() < 1e-12);
        assert_eq!((m.avg_cond, m.max_cond), (4.0, 6.0));
        assert_eq!(m.max_error_jump_px, 0.0);
    }

    #[test]
    fn detour_lowers_quality() {
        let rows = vec![
            row(0.0, 0.0, 0.0, 0.0, 1.0),
            row(5.0, 5.0, 0.0, 0.0, 1.0),
            row(10.0, 0.0, 0.0, 0.0, 1.0),
        ];
        let q = trajectory_quality(&rows);
        assert!((q - 10.0 / (2.0 * 50f64.sqrt())).abs() < 1e-12);
    }
}
