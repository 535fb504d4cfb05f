//! `jo-robust`, our law beside the paper's four: a Kalman (recursive
//! least-squares) estimate of the Jacobian (Qian & Su 2002; the model-less
//! control of Yip & Camarillo, IEEE T-RO 2014) with the SRVS-JO cond guard.
//!
//! Why: Broyden's update (Eq. 18) trusts every secant with the same rate, so
//! under detection noise of the size of a step (eta = 10 px against U(±20)
//! px) the estimate follows the noise; MFVS then drifts to a singular
//! estimate, and the JO laws' PSO, picking the rate that minimises cond in
//! every noisy step, ratchets the estimate towards an isotropic matrix far
//! from the truth. Here:
//!
//! 1. The two rows of J share one 3x3 covariance `P` (both rows see the
//!    same regressor dq). The gain `K = P dq / (dq^T P dq + R)` weighs a
//!    secant by how much the estimate is still uncertain along dq against
//!    the detection noise `R`, so noise averages out instead of being
//!    fitted. `P` grows by a random walk each step (the true Jacobian changes
//!    along the path).
//! 2. `R` (variance of one axis of an observed displacement) is not given:
//!    it is estimated from the innovations, `0.5 |dx - J dq|^2 - dq^T P dq`,
//!    smoothed by `robust_noise_alpha`. No knowledge of the plant enters.
//! 3. The cond guard of SRVS-JO, without its ratchet: if the full update
//!    raises cond by more than `cond_rise_threshold` over cond(J_k), the
//!    largest fraction of it that does not is taken (50 candidate rates, as
//!    the paper's 50 particles). Unlike Eq. 24 it never *chooses* a rate to
//!    lower cond, so noise cannot pull the estimate towards isotropy; like
//!    Eq. 24 it never lets a stalled tube (dq without dx) make the estimate
//!    singular. The covariance shrinks only by the fraction used, so
//!    information that was refused is not counted as learned.
//! 4. One exception to the guard: when over any last two to five motions
//!    the marker went against the way the estimate predicted, by more than
//!    the noise could explain (the observed sum, along the predicted one,
//!    is over twice the noise of a displacement the other way; it
//!    telescopes to the difference of two detections, so noise as large as
//!    a step does not fake it), the whole update is taken. A J0 that is
//!    wrong in sign (initialised under noise) can only be corrected through
//!    a singular estimate, which the guard would refuse for ever while the
//!    marker leaves the view. A stalled tube (no motion beyond the noise)
//!    is not a contradiction, so the guard still keeps a wall from making
//!    the estimate singular.
//! 5. It plans Eq. 6 within the joint limits: a joint the limits would cut
//!    is dropped and the step planned from the others
//!    ([`plan_within_limits`]).
//! 6. When item 4 fires, the estimate was wrong where the tube is now, and
//!    no update from past motions can be trusted to fix it: the servo
//!    ([`super::Servo`]) then measures J afresh by Eq. 7's jogs at that
//!    pose (each joint out by `init_step_rad` and back, six motions, within
//!    the limits) and starts this state again on the result, keeping the
//!    noise estimate ([`RobustEstimator::take_contradiction`]). Why: where
//!    a wall straightens the tube, the Jacobian depends on which way a
//!    joint moves and changes as the tube presses or frees itself, so the
//!    marker runs off under any estimate that learns only from the path
//!    (docs/servo.md, the bending channel: every law 0-17 %, this one
//!    99-100 % with the jogs). A jog that friction holds is repeated
//!    longer ([`super::JacobianInit::remeasure`]). In free space under noise, the jogs also
//!    replace a J0 that noise made wrong in sign. The paper's laws never
//!    jog.
//! 7. It also measures J afresh when the joint limits cut its step and
//!    the rest would make less than half the reference step, once the
//!    joints have travelled two initialisation jogs since J was last
//!    measured. Why: a joint held at its limit is never moved, so its
//!    column is never corrected, and the other joints' motion can change
//!    what it would do. In singular3 the inner tube starts hidden at its
//!    lower limit; an estimate that says retracting it would help (a
//!    one-sided jog under noise) leaves q1 to retract until its limit too,
//!    and then only q3, which rolls the camera, is free: the run ended
//!    there in 6-17 % of runs. Measured where the limits stop it, the
//!    tube's column shows that extending it tilts the camera towards the
//!    target (docs/servo.md, "Where the limits stop the estimate").
//!
//! Everything is in scaled joint units (see `ServoConfig::joint_scale`),
//! which is what makes an isotropic initial covariance meaningful.

use nalgebra::Matrix3;

use super::jacobian::{Jacobian, Pixel, SkipReason, cond, pseudo_inverse, update_guard};
use super::law::{GramPencil, JacobianUpdate};
use crate::config::ServoConfig;
use crate::units::{JointVector, StepLimits};

/// The last motions over which `jo-robust` checks that the marker goes the
/// way its estimate predicts: every run of at least `MIN_WATCH_STEPS` and
/// at most `WATCH_STEPS` of them ending now.
const WATCH_STEPS: usize = 5;
const MIN_WATCH_STEPS: usize = 2;

/// Candidate fractions of the update tried by the cond guard.
const GUARD_CANDIDATES: usize = 50;

/// The Kalman state of `jo-robust`.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustEstimator {
    /// Covariance of each row of J, (px per scaled unit)^2.
    p: Matrix3<f64>,
    /// Random-walk covariance added per step.
    q: f64,
    /// Estimated variance of one axis of an observed displacement, px^2.
    r: f64,
    r_floor: f64,
    alpha: f64,
    /// The last motions: (predicted by the estimate, observed), pixels.
    recent: std::collections::VecDeque<(Pixel, Pixel)>,
    /// The last update found the marker going against the prediction.
    contradicted: bool,
}

impl RobustEstimator {
    /// The state for an estimate starting at `j0` (scaled units).
    pub fn new(cfg: &ServoConfig, j0: &Jacobian) -> Self {
        let rms = (j0.norm_squared() / 6.0).sqrt();
        let rms = if rms.is_finite() && rms > 0.0 {
            rms
        } else {
            1.0
        };
        let sd0 = cfg.robust_initial_sd * rms;
        let drift = cfg.robust_drift * rms;
        // Observed displacements are differences of two detections, so the
        // floor of their variance is twice the floor of one.
        let r_floor = 2.0 * cfg.noise_floor_px.max(1e-3).powi(2);
        // Until the innovations say otherwise, the noise of one detection is
        // assumed as large as one step (eta): a too-large R only slows the
        // first updates, a too-small one fits the first noisy secants.
        let r0 = (2.0 * cfg.eta_px * cfg.eta_px).max(r_floor);
        Self {
            p: Matrix3::identity() * sd0 * sd0,
            recent: Default::default(),
            contradicted: false,
            q: drift * drift,
            r: r0,
            r_floor,
            alpha: cfg.robust_noise_alpha.clamp(1e-3, 1.0),
        }
    }

    /// Over the last [`WATCH_STEPS`] motions the marker moved against the
    /// way the estimate predicted, by more than twice the noise of one
    /// displacement (see item 4 of the module doc).
    ///
    /// Why the observed motion is judged and not the predicted one: a
    /// stalled tube under noise moves "against" the prediction half the
    /// time, by no more than the noise, and must not count; a J0 wrong in
    /// sign whose steps are cut by the step limit predicts little and
    /// moves the marker far the other way, and must.
    fn diverging(&self) -> bool {
        let bound = 2.0 * (2.0 * self.r).sqrt();
        let (mut predicted, mut observed) = (Pixel::zeros(), Pixel::zeros());
        self.recent.iter().rev().enumerate().any(|(k, (p, o))| {
            predicted += p;
            observed += o;
            let length = predicted.norm();
            k + 1 >= MIN_WATCH_STEPS
                && length > self.r_floor.sqrt()
                && -observed.dot(&predicted) / length > bound
        })
    }

    /// Whether the last update found the marker going against the
    /// prediction (item 4); reading it clears it.
    pub fn take_contradiction(&mut self) -> bool {
        std::mem::take(&mut self.contradicted)
    }

    /// The current estimate of the displacement noise variance, px^2.
    pub fn noise_variance(&self) -> f64 {
        self.r
    }

    /// Starts the noise estimate at `variance` (px^2, e.g. the
    /// initialisation's [`InitResult::displacement_noise_px2`]) instead of
    /// the guess of one step's size; ignored unless finite.
    ///
    /// [`InitResult::displacement_noise_px2`]: super::InitResult::displacement_noise_px2
    pub fn start_noise_at(&mut self, variance: f64) {
        if variance.is_finite() {
            self.r = variance.max(self.r_floor);
        }
    }

    /// Folds the motion `(dq, dx)` (scaled units, pixels) into `j`.
    pub fn update(
        &mut self,
        cfg: &ServoConfig,
        j: &Jacobian,
        dq: &JointVector,
        dx: &Pixel,
    ) -> JacobianUpdate {
        let cond_before = cond(j);
        self.p += Matrix3::identity() * self.q;
        if let Err(reason) = update_guard(dq, dx, cfg.min_dq_rad, cfg.noise_floor_px) {
            return JacobianUpdate::skipped(j, cond_before, reason);
        }
        let innovation = dx - j * dq;
        self.recent.push_back((j * dq, *dx));
        if self.recent.len() > WATCH_STEPS {
            self.recent.pop_front();
        }
        let diverging = self.diverging();
        if diverging {
            self.recent.clear();
        }
        self.contradicted = diverging;
        let pdq = self.p * dq;
        let spread = dq.dot(&pdq).max(0.0);
        let gain = pdq / (spread + self.r);
        let full = innovation * gain.transpose();
        let cond_full = cond(&(j + full));
        let limit = cond_before * (1.0 + cfg.cond_rise_threshold);
        let fraction = if diverging || !cond_before.is_finite() || cond_full <= limit {
            1.0
        } else {
            let pencil = GramPencil::new(j, &full);
            (0..GUARD_CANDIDATES)
                .map(|i| 1.0 - i as f64 / GUARD_CANDIDATES as f64)
                .find(|&k| pencil.cond(k) <= limit)
                .unwrap_or(0.0)
        };
        let jacobian = j + full * fraction;
        self.p -= gain * pdq.transpose() * fraction;
        // Keep P symmetric against rounding.
        self.p = (self.p + self.p.transpose()) * 0.5;
        let sample = 0.5 * innovation.norm_squared() - spread;
        self.r = ((1.0 - self.alpha) * self.r + self.alpha * sample).max(self.r_floor);
        JacobianUpdate {
            jacobian,
            kappa: fraction,
            pso_iterations: 0,
            cond_before,
            cond_candidate: cond_full,
            cond_after: cond(&jacobian),
            skipped: None::<SkipReason>,
        }
    }
}

/// `jo-robust`'s step (scaled units): Eq. 6, re-planned without any joint
/// that the limits would cut.
///
/// Why: the CTR is redundant (three joints, two image coordinates), and
/// cutting a joint at its limit after planning leaves only the other
/// joints' share of the step, so the marker creeps or stops while the free
/// joints could make the whole motion (under noise the estimate leans on
/// q1, which then runs into its limit and the run ends there). As in the
/// saturation in the null space of Flacco et al. (2012), each joint that
/// would cross its limit is dropped (its column zeroed) and the step is
/// planned again from the others, while two remain. The limits are the ones
/// the host enforces anyway; nothing of the plant enters. `at` is the motor
/// position (motor radians).
pub fn plan_within_limits(
    j: &Jacobian,
    dx_d: &Pixel,
    at: &JointVector,
    limits: &StepLimits,
    scale: &JointVector,
) -> JointVector {
    let mut free = JointVector::repeat(1.0);
    loop {
        let usable = j * Matrix3::from_diagonal(&free);
        let dq_s = (pseudo_inverse(&usable) * dx_d).component_mul(&free);
        let dq = dq_s.component_mul(scale);
        let cut = limits.clamp(at, &dq) - limits.within_max_step(&dq);
        match (0..3).find(|&i| free[i] > 0.0 && cut[i].abs() > 1e-9) {
            Some(i) if free.sum() > 2.0 => free[i] = 0.0,
            _ => return dq_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> ServoConfig {
        ServoConfig::default()
    }

    #[test]
    fn noise_free_secants_converge_to_the_true_jacobian() {
        let truth = Jacobian::new(10.0, -3.0, 20.0, 2.0, 12.0, -5.0);
        let mut j = Jacobian::new(8.0, 0.0, 15.0, 0.0, 10.0, 0.0);
        let mut est = RobustEstimator::new(&cfg(), &j);
        let dirs = [
            JointVector::new(1.0, 0.0, 0.0),
            JointVector::new(0.0, 1.0, 0.0),
            JointVector::new(0.0, 0.0, 1.0),
            JointVector::new(0.5, -0.5, 0.3),
        ];
        let start = (j - truth).norm();
        for k in 0..40 {
            let dq = dirs[k % 4];
            j = est.update(&cfg(), &j, &dq, &(truth * dq)).jacobian;
        }
        assert!((j - truth).norm() < 0.1 * start, "{j} vs {truth}");
    }

    /// The default limits; the motors read zero at q = (50 mm, 50 mm, 0),
    /// so q1 has 30 mm (~23.6 motor rad) to its lower limit.
    fn limits() -> StepLimits {
        crate::config::Config::default().motors.step_limits()
    }

    #[test]
    fn a_step_within_the_limits_is_the_pseudo_inverse_step() {
        let j = Jacobian::new(10.0, -3.0, 20.0, 2.0, 12.0, -5.0);
        let dx = Pixel::new(4.0, -3.0);
        let ones = JointVector::repeat(1.0);
        let dq = plan_within_limits(&j, &dx, &JointVector::zeros(), &limits(), &ones);
        assert!((dq - pseudo_inverse(&j) * dx).norm() < 1e-12);
    }

    #[test]
    fn a_joint_at_its_limit_is_dropped_and_the_others_make_the_whole_motion() {
        // q1 carries most of the planned motion, in the direction of its
        // lower limit, where it already is.
        let j = Jacobian::new(20.0, 2.0, 1.0, 1.0, 3.0, 10.0);
        let dx = Pixel::new(-10.0, 0.0);
        let lim = limits();
        let at_lower = lim.map.motor_from_joint(&lim.q_min);
        let at = JointVector::new(at_lower[0], 0.0, 0.0);
        let ones = JointVector::repeat(1.0);
        assert!(
            (pseudo_inverse(&j) * dx)[0] < -0.4,
            "the plain step uses q1"
        );
        let dq = plan_within_limits(&j, &dx, &at, &lim, &ones);
        assert_eq!(dq[0], 0.0);
        assert!((j * dq - dx).norm() < 1e-9, "q2 and q3 make it all: {dq}");
        // Cutting after planning, as the literal laws do, loses most of it.
        let cut = lim.clamp(&at, &(pseudo_inverse(&j) * dx));
        assert!((j * cut - dx).norm() > 5.0);
    }

    /// Feeds `steps` secants along q1 where the marker moves by `moved`
    /// px while the estimate predicts as much the other way (q2's column is
    /// twice as long, so shrinking q1's raises cond); returns the updates.
    fn contradicted(moved: f64, steps: usize) -> Vec<JacobianUpdate> {
        let mut j = Jacobian::new(-moved, 0.0, 0.0, 0.0, 2.0 * moved, 0.0);
        let mut est = RobustEstimator::new(&cfg(), &j);
        let dq = JointVector::new(1.0, 0.0, 0.0);
        (0..steps)
            .map(|_| {
                let u = est.update(&cfg(), &j, &dq, &Pixel::new(moved, 0.0));
                j = u.jacobian;
                u
            })
            .collect()
    }

    fn within_guard(u: &JacobianUpdate) -> bool {
        u.cond_after <= u.cond_before * (1.0 + cfg().cond_rise_threshold) + 1e-9
    }

    #[test]
    fn a_marker_that_keeps_going_the_other_way_overrides_the_cond_guard() {
        // Flipping q1's column passes through a singular estimate, which
        // the guard refuses step by step; contradictions in a row that the
        // noise cannot explain are a measurement, and the whole update is
        // taken, within the watch window.
        let updates = contradicted(20.0, WATCH_STEPS);
        let first = updates
            .iter()
            .position(|u| !within_guard(u))
            .unwrap_or_else(|| panic!("no override in {updates:?}"));
        assert!(first + 1 >= MIN_WATCH_STEPS, "override after one motion");
        let over = &updates[first];
        assert_eq!(over.kappa, 1.0, "{over:?}");
        let q1 = |k: usize| updates[k].jacobian[(0, 0)];
        let guarded_step = q1(first - 1) - if first >= 2 { q1(first - 2) } else { -20.0 };
        assert!(
            q1(first) - q1(first - 1) > 2.0 * guarded_step,
            "the override moves q1's column further towards +20: {:?}",
            updates
                .iter()
                .map(|u| u.jacobian[(0, 0)])
                .collect::<Vec<_>>()
        );
    }

    #[test]
    fn the_noise_estimate_starts_where_it_is_told_within_its_floor() {
        let mut est = RobustEstimator::new(&cfg(), &Jacobian::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0));
        // Until told, one step's size: 2 eta^2.
        assert_eq!(est.noise_variance(), 2.0 * cfg().eta_px.powi(2));
        est.start_noise_at(16.7);
        assert_eq!(est.noise_variance(), 16.7);
        est.start_noise_at(0.0);
        assert_eq!(est.noise_variance(), 2.0 * cfg().noise_floor_px.powi(2));
        est.start_noise_at(f64::NAN);
        assert_eq!(est.noise_variance(), 2.0 * cfg().noise_floor_px.powi(2));
    }

    #[test]
    fn contradictions_within_the_noise_leave_the_guard_in_charge() {
        assert!(contradicted(1.0, 20).iter().all(within_guard));
    }

    /// A contradiction is reported once, for the servo's re-measurement;
    /// noise-sized ones never are.
    #[test]
    fn a_contradiction_is_reported_once() {
        let run = |moved: f64| {
            let mut j = Jacobian::new(-moved, 0.0, 0.0, 0.0, 2.0 * moved, 0.0);
            let mut est = RobustEstimator::new(&cfg(), &j);
            let dq = JointVector::new(1.0, 0.0, 0.0);
            (0..WATCH_STEPS)
                .map(|_| {
                    j = est
                        .update(&cfg(), &j, &dq, &Pixel::new(moved, 0.0))
                        .jacobian;
                    let reported = est.take_contradiction();
                    assert!(!est.take_contradiction(), "reported twice");
                    reported
                })
                .filter(|&r| r)
                .count()
        };
        assert!(run(20.0) >= 1);
        assert_eq!(run(1.0), 0);
    }

    /// Feeds 30 secants along one dq of a tube that does not move; the
    /// detections give `observed(k)` instead of zero. Returns the updates.
    fn stalled(observed: impl Fn(usize) -> Pixel) -> Vec<JacobianUpdate> {
        // The servo folds a stall in despite the noise floor (see Servo::step).
        let cfg = ServoConfig {
            noise_floor_px: 0.0,
            ..ServoConfig::default()
        };
        let mut j = Jacobian::new(10.0, 0.0, 3.0, 0.0, 10.0, 3.0);
        let mut est = RobustEstimator::new(&cfg, &j);
        let dq = JointVector::new(1.0, 0.5, 0.0);
        (0..30)
            .map(|k| {
                let u = est.update(&cfg, &j, &dq, &observed(k));
                j = u.jacobian;
                u
            })
            .collect()
    }

    #[test]
    fn a_stalled_tube_never_raises_cond_past_the_guard() {
        assert!(stalled(|_| Pixel::zeros()).iter().all(within_guard));
    }

    #[test]
    fn a_stalled_tube_under_noise_never_overrides_the_guard() {
        // The detections jitter by a pixel, here always a little against
        // the prediction: no contradiction.
        let jitter =
            |k: usize| Pixel::new(-1.0, -0.5) * if k.is_multiple_of(2) { 1.0 } else { 0.3 };
        assert!(stalled(jitter).iter().all(within_guard));
    }
}
