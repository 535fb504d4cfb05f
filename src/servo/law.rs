//! The paper's four servo laws (Secs. IV-V), each split into the two halves of a
//! control step:
//!
//! 1. [`update_jacobian`]: fold the last motion `(dq, dx)` into the estimate,
//!    `J_k -> J_k+1` (Eq. 18). MFVS and SRVS-GP use the constant rate kappa;
//!    SRVS-JO-CN / -CND take the constant-kappa candidate and, when its cond
//!    rises by more than `cond_rise_threshold` over cond(J_k), let a PSO pick
//!    kappa in `[kappa_min, kappa_max]` minimising Eq. 24 or Eq. 25.
//! 2. [`plan_step`]: turn the desired image displacement into a motor
//!    increment, `dq = J^+ dx_d` (Eq. 6), or for SRVS-GP the gradient
//!    projection step of Eq. 19 when the estimated cond gradient says the
//!    plain step would raise cond (Sec. V.B).
//!
//! Our fifth law, `jo-robust`, plans like MFVS (Eq. 6) but updates with the
//! Kalman estimator of [`super::robust`], which keeps state between steps;
//! [`super::Servo`] dispatches to it.
//!
//! All of this works in scaled joint units (`ServoConfig::joint_scale`): J
//! in px per scaled unit, dq in scaled units.
//!
//! Clamping to the maximum step and the joint limits is applied by the
//! caller ([`super::Servo`]) for every law alike.

use nalgebra::{Matrix2, Matrix3, RowVector3};
use rand::Rng;

use super::jacobian::{
    Jacobian, Pixel, SkipReason, broyden_direction, cond, cond_of_gram, pseudo_inverse,
    update_guard,
};
use super::pso::{PsoParams, minimize};
use crate::config::{LawName, ServoConfig};
use crate::units::JointVector;

/// The law enum is the config's: one name for the TOML, the CLI and the code.
pub use crate::config::LawName as Law;

impl LawName {
    /// All laws: the paper's four in its table order, then ours.
    pub const ALL: [LawName; 5] = [
        LawName::Mfvs,
        LawName::Gp,
        LawName::JoCn,
        LawName::JoCnd,
        LawName::JoRobust,
    ];

    /// The short name used on the CLI, in JSON and in file names.
    pub fn key(self) -> &'static str {
        match self {
            LawName::Mfvs => "mfvs",
            LawName::Gp => "gp",
            LawName::JoCn => "jo-cn",
            LawName::JoCnd => "jo-cnd",
            LawName::JoRobust => "jo-robust",
        }
    }

    /// The paper's name.
    pub fn paper_name(self) -> &'static str {
        match self {
            LawName::Mfvs => "MFVS",
            LawName::Gp => "SRVS-GP",
            LawName::JoCn => "SRVS-JO-CN",
            LawName::JoCnd => "SRVS-JO-CND",
            LawName::JoRobust => "JO-robust",
        }
    }

    /// Parses a CLI/JSON key (`mfvs`, `gp`, `jo-cn`, `jo-cnd`, `jo-robust`).
    pub fn from_key(s: &str) -> Option<LawName> {
        LawName::ALL.into_iter().find(|l| l.key() == s.trim())
    }

    /// The law after this one in [`LawName::ALL`]'s order, wrapping (the
    /// console's `l` key).
    pub fn next(self) -> LawName {
        let i = LawName::ALL.iter().position(|l| *l == self).unwrap_or(0);
        LawName::ALL[(i + 1) % LawName::ALL.len()]
    }

    /// Whether the law adds a null-space step to the pseudo-inverse motion
    /// (SRVS-GP, Eq. 19).
    pub fn uses_null_space_step(self) -> bool {
        matches!(self, LawName::Gp)
    }

    /// Whether the law keeps its own recursive (Kalman) estimate of J between
    /// steps instead of the Broyden update (our `jo-robust`).
    pub fn keeps_a_kalman_estimate(self) -> bool {
        matches!(self, LawName::JoRobust)
    }

    fn optimises_kappa(self) -> bool {
        matches!(self, LawName::JoCn | LawName::JoCnd)
    }
}

/// What happened to the Jacobian estimate in one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JacobianUpdate {
    /// The estimate after the update (equal to the input when skipped).
    pub jacobian: Jacobian,
    /// Rate used (the constant kappa unless the PSO chose another; 0 when skipped).
    pub kappa: f64,
    /// PSO iterations (0 when the PSO did not run).
    pub pso_iterations: usize,
    /// cond(J_k) before the update.
    pub cond_before: f64,
    /// cond of the constant-kappa candidate.
    pub cond_candidate: f64,
    /// cond(J_k+1).
    pub cond_after: f64,
    /// Set when a guard skipped the update.
    pub skipped: Option<SkipReason>,
}

impl JacobianUpdate {
    /// No update: the estimate `j` (of cond `cond_before`) stays as it is.
    pub fn skipped(j: &Jacobian, cond_before: f64, reason: SkipReason) -> Self {
        Self {
            jacobian: *j,
            kappa: 0.0,
            pso_iterations: 0,
            cond_before,
            cond_candidate: cond_before,
            cond_after: cond_before,
            skipped: Some(reason),
        }
    }
}

/// The JO objective for rate `kappa`, from precomputed Gram terms:
/// `(J + k B)(J + k B)^T = G0 + k G1 + k^2 G2`.
pub(crate) struct GramPencil {
    g0: Matrix2<f64>,
    g1: Matrix2<f64>,
    g2: Matrix2<f64>,
}

impl GramPencil {
    pub(crate) fn new(j: &Jacobian, b: &Jacobian) -> Self {
        let jb = j * b.transpose();
        Self {
            g0: j * j.transpose(),
            g1: jb + jb.transpose(),
            g2: b * b.transpose(),
        }
    }

    pub(crate) fn cond(&self, kappa: f64) -> f64 {
        cond_of_gram(&(self.g0 + self.g1 * kappa + self.g2 * (kappa * kappa)))
    }
}

/// The JO objective: Eq. 24 (cond of J_k+1) for CN, Eq. 25
/// (|cond(J_k+1) - cond(J_k)|) for CND. `None` for the other laws.
pub fn jo_objective(law: LawName, cond_next: f64, cond_now: f64) -> Option<f64> {
    match law {
        LawName::JoCn => Some(cond_next),
        LawName::JoCnd => Some((cond_next - cond_now).abs()),
        LawName::Mfvs | LawName::Gp | LawName::JoRobust => None,
    }
}

/// Chooses kappa for a JO law by PSO; never returns a rate whose objective
/// is worse than the constant-kappa candidate's (it seeds the swarm).
/// Returns `(kappa, objective, iterations)`.
pub fn optimise_kappa<R: Rng + ?Sized>(
    law: LawName,
    cfg: &ServoConfig,
    j: &Jacobian,
    dq: &JointVector,
    dx: &Pixel,
    rng: &mut R,
) -> (f64, f64, usize) {
    let b = broyden_direction(j, dq, dx);
    let pencil = GramPencil::new(j, &b);
    let cond_now = cond(j);
    let objective = |k: f64| jo_objective(law, pencil.cond(k), cond_now).unwrap_or(f64::INFINITY);
    let candidate = objective(cfg.kappa);
    let result = minimize(
        objective,
        cfg.kappa_min,
        cfg.kappa_max,
        &[cfg.kappa],
        &PsoParams::from_config(cfg),
        rng,
    );
    if result.value <= candidate {
        (result.x, result.value, result.iterations)
    } else {
        (cfg.kappa, candidate, result.iterations)
    }
}

/// Step 1 of a control step: fold the last motion into the estimate
/// (`jo-robust` keeps state and is updated by [`super::robust`] instead;
/// given here it gets the constant-kappa update of MFVS).
pub fn update_jacobian<R: Rng + ?Sized>(
    law: LawName,
    cfg: &ServoConfig,
    j: &Jacobian,
    dq: &JointVector,
    dx: &Pixel,
    rng: &mut R,
) -> JacobianUpdate {
    let cond_before = cond(j);
    if let Err(reason) = update_guard(dq, dx, cfg.min_dq_rad, cfg.noise_floor_px) {
        return JacobianUpdate::skipped(j, cond_before, reason);
    }
    let b = broyden_direction(j, dq, dx);
    let candidate = j + b * cfg.kappa;
    let cond_candidate = cond(&candidate);
    // A NaN/inf candidate counts as rising.
    let rises =
        cond_candidate.is_nan() || cond_candidate > cond_before * (1.0 + cfg.cond_rise_threshold);
    let (kappa, pso_iterations) = if law.optimises_kappa() && rises {
        let (k, _, it) = optimise_kappa(law, cfg, j, dq, dx, rng);
        (k, it)
    } else {
        (cfg.kappa, 0)
    };
    let jacobian = j + b * kappa;
    JacobianUpdate {
        jacobian,
        kappa,
        pso_iterations,
        cond_before,
        cond_candidate,
        cond_after: cond(&jacobian),
        skipped: None,
    }
}

/// SRVS-GP's estimate of the gradient of cond with respect to the motors
/// (Eq. 21), a row vector: cond change per motor radian.
pub fn update_cond_gradient(
    grad: &RowVector3<f64>,
    dq: &JointVector,
    dcond: f64,
) -> RowVector3<f64> {
    let n2 = dq.norm_squared();
    if n2 <= 0.0 || !dcond.is_finite() {
        return *grad;
    }
    grad + (dcond - (grad * dq)[0]) * dq.transpose() / n2
}

/// Step 2 of a control step: the motor increment for desired displacement
/// `dx_d`. Returns `(dq, used_gradient_projection)`.
pub fn plan_step(
    law: LawName,
    cfg: &ServoConfig,
    j: &Jacobian,
    dx_d: &Pixel,
    cond_gradient: &RowVector3<f64>,
) -> (JointVector, bool) {
    let pinv = pseudo_inverse(j);
    let dq = pinv * dx_d;
    if law != LawName::Gp {
        return (dq, false);
    }
    // Sec. V.B: project only when the plain step is estimated to raise cond.
    let rising = (cond_gradient * dq)[0] > 0.0;
    if !rising {
        return (dq, false);
    }
    let null = Matrix3::identity() - pinv * j;
    let gp = dq - null * cond_gradient.transpose() * cfg.gamma;
    if gp.iter().all(|v| v.is_finite()) {
        (gp, true)
    } else {
        (dq, false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn law_keys_round_trip() {
        for l in LawName::ALL {
            assert_eq!(LawName::from_key(l.key()), Some(l));
        }
        assert_eq!(LawName::from_key("pid"), None);
    }

    #[test]
    fn pencil_matches_direct_cond() {
        let j = Jacobian::new(3.0, -1.0, 0.5, 0.2, 2.0, -4.0);
        let b = Jacobian::new(0.1, 0.4, -0.3, 1.0, 0.0, 0.2);
        let p = GramPencil::new(&j, &b);
        for k in [0.0, 0.3, 1.0] {
            let want = cond(&(j + b * k));
            assert!((p.cond(k) - want).abs() < 1e-9 * want);
        }
    }

    #[test]
    fn mfvs_uses_constant_kappa() {
        let cfg = ServoConfig::default();
        let j = Jacobian::new(10.0, 0.0, 0.0, 0.0, 10.0, 0.0);
        let dq = JointVector::new(1.0, 0.0, 0.0);
        let dx = Pixel::new(0.0, 10.0);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let u = update_jacobian(LawName::Mfvs, &cfg, &j, &dq, &dx, &mut rng);
        assert_eq!(u.kappa, cfg.kappa);
        assert_eq!(u.pso_iterations, 0);
    }

    #[test]
    fn gp_step_keeps_image_motion() {
        let cfg = ServoConfig::default();
        let j = Jacobian::new(10.0, 2.0, 1.0, 0.5, 8.0, 3.0);
        let grad = RowVector3::new(1.0, 1.0, 1.0);
        let dx = Pixel::new(3.0, 4.0);
        let (dq, used) = plan_step(LawName::Gp, &cfg, &j, &dx, &grad);
        if used {
            assert!((j * dq - dx).norm() < 1e-9);
        }
    }
}
