//! One control step as the studies, the run log and the reports see it.
//!
//! `ctrvs sim` writes one CSV of these per run; the console's run log writes
//! the same fields (plus mode and event columns); `ctrvs report` and the study
//! plots read them back. One type keeps all three in step.

use serde::{Deserialize, Serialize};

/// A control step: what was seen, what was wanted, what was commanded, and
/// the Jacobian estimate after the step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    pub step: usize,
    /// Seconds since the run started (simulated time in studies).
    pub t_s: f64,
    /// Observed marker position, pixels.
    pub u: f64,
    pub v: f64,
    /// Target, pixels.
    pub target_u: f64,
    pub target_v: f64,
    /// Next reference point (Eq. 5), pixels.
    pub ref_u: f64,
    pub ref_v: f64,
    /// Distance from marker to target, pixels.
    pub error_px: f64,
    /// Commanded increment, motor radians.
    pub dq1: f64,
    pub dq2: f64,
    pub dq3: f64,
    /// Joint values after the step: mm, mm, rad.
    pub q1: f64,
    pub q2: f64,
    pub q3: f64,
    /// The 2x3 Jacobian estimate, row-major, pixels per motor radian.
    pub j11: f64,
    pub j12: f64,
    pub j13: f64,
    pub j21: f64,
    pub j22: f64,
    pub j23: f64,
    /// Condition number of the Jacobian (Eq. 20).
    pub cond: f64,
    /// Update rate used for this step's Broyden update.
    pub kappa: f64,
    /// PSO iterations run in this step (0 when the PSO did not run).
    pub pso_iterations: usize,
    /// Detection time for this step's frame, milliseconds (0 in geometry-only runs).
    pub detect_ms: f64,
}
