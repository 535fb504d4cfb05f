//! The servo core: pure math shared by the console, the studies and the
//! tests (no I/O, no clock; the only randomness is the PSO's, from an RNG
//! the caller hands in).
//!
//! # Driving it (the console's contract)
//!
//! ```text
//! // 1. Jacobian initialisation (Eq. 7), one move at a time:
//! let mut init = JacobianInit::new(&config.servo);
//! while init.wants_observation() { init.observe(marker_now); }  // base pose
//! while let Some(dq) = init.next_move() {
//!     let applied = motors.start_move(&dq)?;     // ... wait for idle ...
//!     init.observe_applied(&applied, marker_after_move);
//!     while init.wants_observation() { init.observe(next_marker); }
//! }
//! let r = init.result().expect("finished")?;    // InitResult, or InitRefusal
//!
//! // 2. Servoing, one step per observation:
//! let mut servo = Servo::new(&config, LawName::JoCn, r.j0);
//! servo.assume_displacement_noise(r.displacement_noise_px2);  // jo-robust
//! let mut applied = JointVector::zeros();        // nothing moved yet
//! loop {
//!     let out = servo.step(marker, &applied, &motor_position, &mut rng);
//!     log(out.to_record(step, t_s, q_after));
//!     if out.status.is_final() { break }
//!     applied = motors.start_move(&out.dq)?;     // what really went out
//! }
//! ```

pub mod init;
pub mod jacobian;
pub mod law;
pub mod metrics;
pub mod pso;
pub mod reference;
pub mod robust;

use nalgebra::{Matrix3, RowVector3};
use rand::Rng;

pub use init::{InitRefusal, InitResult, JacobianInit};
pub use jacobian::{Ellipse, Jacobian, Pixel, SkipReason, cond, ellipse};
pub use law::{JacobianUpdate, Law};
pub use metrics::{Outcome, RunMetrics};
pub use robust::RobustEstimator;

use crate::config::{Config, LawName, ServoConfig};
use crate::trace::StepRecord;
use crate::units::JointVector;
use crate::units::StepLimits;

/// A motion the estimate predicted to move the marker by this many `eta`
/// but that stayed below the noise floor is folded in anyway (see `step`).
const STUCK_FACTOR: f64 = 2.0;

/// jo-robust measures J afresh when the joint limits cut its step and what
/// is left would make less than this share of the reference step
/// (robust.rs, item 7).
const BLOCKED_PROGRESS: f64 = 0.5;

/// ... but only after the joints travelled this far (scaled units, one
/// being an initialisation jog) since J was last measured: an estimate
/// just measured that the limits block is not measured again at the same
/// pose; the step makes what the limits leave, and the run ends at the
/// joint limit when that is nothing.
const REMEASURE_TRAVEL: f64 = 2.0;

/// Why a run ended without reaching the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailReason {
    /// No marker for `safety.marker_lost_frames` consecutive steps.
    MarkerLost,
    /// The joint limits leave no usable motion towards the reference.
    JointLimit,
    /// cond(J) exceeded `safety.cond_hard_limit`.
    CondHardLimit,
    /// `servo.max_steps` steps without reaching the target.
    StepCap,
    /// Jacobian initialisation refused (never returned by [`Servo::step`];
    /// the studies use it for runs that could not start).
    InitRefused,
}

impl FailReason {
    /// Short name for tables and CSVs.
    pub fn key(self) -> &'static str {
        match self {
            FailReason::MarkerLost => "marker_lost",
            FailReason::JointLimit => "joint_limit",
            FailReason::CondHardLimit => "cond_limit",
            FailReason::StepCap => "step_cap",
            FailReason::InitRefused => "init_refused",
        }
    }
}

/// What a step decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepStatus {
    /// Move by `dq` and call `step` again after the move.
    Moving,
    /// The marker is within `servo.target_radius_px` of the target; `dq` = 0.
    Reached,
    /// No marker this step (`consecutive` so far); `dq` = 0, the estimate is
    /// untouched, and motion applied meanwhile is remembered for the next
    /// update.
    MarkerLost { consecutive: u32 },
    /// The run is over; `dq` = 0.
    Failed(FailReason),
}

impl StepStatus {
    /// Reached or failed: stop calling `step`.
    pub fn is_final(&self) -> bool {
        matches!(self, StepStatus::Reached | StepStatus::Failed(_))
    }
}

/// Everything one control step decided, for commanding, display and logs.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutcome {
    pub status: StepStatus,
    /// Motor increment to command, motor radians, already clamped to the
    /// maximum step and the joint limits (zero unless `Moving`).
    pub dq: JointVector,
    /// The observation this step used.
    pub marker: Option<Pixel>,
    /// The target.
    pub target: Pixel,
    /// Next reference point (Eq. 5); the marker itself when lost.
    pub reference: Pixel,
    /// |marker - target|, pixels (NaN when lost).
    pub error_px: f64,
    /// The estimate this step planned with (after folding in the last
    /// motion), pixels per motor radian (what the run log stores).
    pub jacobian: Jacobian,
    /// The same estimate in pixels per scaled joint unit, the one the law
    /// conditions and inverts (see `ServoConfig::joint_scale`).
    pub jacobian_scaled: Jacobian,
    /// cond of `jacobian_scaled` (Eq. 20): the cond shown, logged,
    /// optimised and limited.
    pub cond: f64,
    /// cond (scaled) before this step's update.
    pub cond_before: f64,
    /// Rate used by this step's update (0 when skipped).
    pub kappa: f64,
    /// PSO iterations in this step (0 when the PSO did not run).
    pub pso_iterations: usize,
    /// Set when the update was skipped by a guard (or there was no motion yet).
    pub update_skipped: Option<SkipReason>,
    /// SRVS-GP took the gradient-projection step (Eq. 19).
    pub used_gradient_projection: bool,
    /// The limits changed the planned increment.
    pub clamped: bool,
    /// jo-robust starts measuring J afresh with this step's jog, and why:
    /// the console says so, as the six jogs that follow are not steps
    /// towards the target.
    pub remeasure_started: Option<RemeasureReason>,
    /// jo-robust's re-measurement repeats this step's jog longer, as the
    /// last one left the marker still (friction?): the joint and the new
    /// length in `init_step_rad`s. The console says so, as the joint then
    /// moves further than a jog of the initialisation.
    pub jog_repeated: Option<(usize, f64)>,
}

impl StepOutcome {
    /// Whether this step ends the run.
    pub fn done(&self) -> bool {
        self.status.is_final()
    }

    /// The shared log row. `q_after` is the joint configuration (mm, mm,
    /// rad) after `dq` was applied, `t_s` the caller's time stamp.
    pub fn to_record(&self, step: usize, t_s: f64, q_after: &JointVector) -> StepRecord {
        let m = self.marker.unwrap_or(Pixel::new(f64::NAN, f64::NAN));
        let j = jacobian::to_row_major(&self.jacobian);
        StepRecord {
            step,
            t_s,
            u: m.x,
            v: m.y,
            target_u: self.target.x,
            target_v: self.target.y,
            ref_u: self.reference.x,
            ref_v: self.reference.y,
            error_px: self.error_px,
            dq1: self.dq[0],
            dq2: self.dq[1],
            dq3: self.dq[2],
            q1: q_after[0],
            q2: q_after[1],
            q3: q_after[2],
            j11: j[0],
            j12: j[1],
            j13: j[2],
            j21: j[3],
            j22: j[4],
            j23: j[5],
            cond: self.cond,
            kappa: self.kappa,
            pso_iterations: self.pso_iterations,
            detect_ms: 0.0,
        }
    }
}

/// Why `jo-robust` measures J afresh (robust.rs, items 6 and 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RemeasureReason {
    /// The marker went against the estimate.
    Contradicted,
    /// The joint limits cut the step and the rest would not make half of
    /// it.
    BlockedByLimits,
}

impl RemeasureReason {
    /// What the run log and the console's event panel say.
    pub fn text(self) -> &'static str {
        match self {
            Self::Contradicted => {
                "the marker went against the estimate: measuring J again (each joint out and back)"
            }
            Self::BlockedByLimits => {
                "the joint limits leave the step unmade: measuring J again (each joint out and back)"
            }
        }
    }
}

/// `jo-robust`'s re-measurement of J in progress (robust.rs, item 6).
#[derive(Debug, Clone)]
struct Reprobe {
    init: JacobianInit,
    /// A jog was commanded since the last observation: the next one comes
    /// with the increment the motors really made.
    jogged: bool,
}

/// A per-law controller, stepped once per observation.
#[derive(Debug, Clone)]
pub struct Servo {
    /// `config.servo` with `min_dq_rad` = 0 (that guard is `min_dq_rad`).
    cfg: ServoConfig,
    min_dq_rad: f64,
    law: LawName,
    limits: StepLimits,
    cond_hard_limit: f64,
    marker_lost_frames: u32,
    target: Pixel,
    /// Motor radians per scaled unit, per joint.
    scale: JointVector,
    /// The estimate, pixels per scaled unit.
    j: Jacobian,
    /// The same estimate, pixels per motor radian.
    j_motor: Jacobian,
    /// SRVS-GP's cond gradient, per scaled unit.
    cond_gradient: RowVector3<f64>,
    /// `jo-robust`'s Kalman state.
    robust: Option<RobustEstimator>,
    /// `jo-robust`'s re-measurement of J by Eq. 7's jogs, while it runs.
    reprobe: Option<Reprobe>,
    last_marker: Option<Pixel>,
    /// Joint travel (scaled units, summed) since J was last measured.
    travel_since_measure: f64,
    /// Motion applied since `last_marker` was seen.
    pending_dq: JointVector,
    lost: u32,
    steps: usize,
}

impl Servo {
    /// A controller for `law` starting from `j0` (from [`JacobianInit`]),
    /// pixels per motor radian. Uses `config.servo` (gains, target, joint
    /// scale), `config.motors` (maximum step, joint limits) and
    /// `config.safety` (cond hard limit, marker-lost count).
    pub fn new(config: &Config, law: LawName, j0: Jacobian) -> Self {
        let scale = config.servo.joint_scale();
        let j = j0 * Matrix3::from_diagonal(&scale);
        // The TinyStep guard is applied here on motor radians; the laws see
        // scaled increments.
        let mut cfg = config.servo.clone();
        cfg.min_dq_rad = 0.0;
        Self {
            min_dq_rad: config.servo.min_dq_rad,
            robust: law
                .keeps_a_kalman_estimate()
                .then(|| RobustEstimator::new(&cfg, &j)),
            cfg,
            scale,
            law,
            limits: config.motors.step_limits(),
            cond_hard_limit: config.safety.cond_hard_limit,
            marker_lost_frames: config.safety.marker_lost_frames,
            target: Pixel::new(config.servo.target_px[0], config.servo.target_px[1]),
            j,
            j_motor: j0,
            cond_gradient: RowVector3::zeros(),
            reprobe: None,
            last_marker: None,
            travel_since_measure: 0.0,
            pending_dq: JointVector::zeros(),
            lost: 0,
            steps: 0,
        }
    }

    /// What the initialisation measured of the detection noise (see
    /// [`InitResult::displacement_noise_px2`]): `jo-robust` starts its
    /// noise estimate there; the other laws keep none.
    pub fn assume_displacement_noise(&mut self, variance_px2: f64) {
        if let Some(r) = &mut self.robust {
            r.start_noise_at(variance_px2);
        }
    }

    /// Moves the target (the operator picked another point).
    pub fn set_target(&mut self, target: Pixel) {
        self.target = target;
    }

    pub fn target(&self) -> Pixel {
        self.target
    }

    pub fn law(&self) -> LawName {
        self.law
    }

    /// The current estimate, pixels per motor radian (give it to
    /// [`Servo::new`] to continue with another law).
    pub fn jacobian(&self) -> &Jacobian {
        &self.j_motor
    }

    /// The current estimate, pixels per scaled joint unit.
    pub fn jacobian_scaled(&self) -> &Jacobian {
        &self.j
    }

    /// Motor radians per scaled unit, per joint.
    pub fn joint_scale(&self) -> JointVector {
        self.scale
    }

    fn to_motor(&self, j: &Jacobian) -> Jacobian {
        j * Matrix3::from_diagonal(&self.scale.map(|s| 1.0 / s))
    }

    /// Control steps taken (marker-lost steps included).
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// One control step.
    ///
    /// * `marker`: this step's observation (`None` = not detected).
    /// * `applied_dq`: the increment the motors really executed since the
    ///   previous call (what `Motors::start_move` returned; zero on the first).
    /// * `motor_position`: motor radians from zero now, for the joint limits.
    /// * `rng`: the PSO's randomness.
    pub fn step<R: Rng + ?Sized>(
        &mut self,
        marker: Option<Pixel>,
        applied_dq: &JointVector,
        motor_position: &JointVector,
        rng: &mut R,
    ) -> StepOutcome {
        self.steps += 1;
        self.pending_dq += applied_dq;
        self.travel_since_measure += applied_dq.component_div(&self.scale).norm();
        let cond_now = cond(&self.j);
        let Some(x) = marker.filter(|m| m.iter().all(|v| v.is_finite())) else {
            self.lost += 1;
            let status = if self.lost >= self.marker_lost_frames {
                StepStatus::Failed(FailReason::MarkerLost)
            } else {
                StepStatus::MarkerLost {
                    consecutive: self.lost,
                }
            };
            let reference = self.last_marker.unwrap_or(self.target);
            return self.idle(status, None, reference, f64::NAN, cond_now, None);
        };
        self.lost = 0;

        // 0. jo-robust re-measuring J: the next jog, or the new estimate.
        let mut reprobed = false;
        if let Some(probe) = self.reprobe.as_mut() {
            let init = &mut probe.init;
            if std::mem::take(&mut probe.jogged) {
                init.observe_applied(applied_dq, Some(x));
            } else {
                init.observe(Some(x));
            }
            if init.wants_observation() {
                // More frames at this pose (`init_frames_per_pose`).
                return self.jog(x, &JointVector::zeros(), motor_position, None);
            }
            let repeated = init.take_repeated();
            if let Some(dq) = init.next_move() {
                probe.jogged = true;
                let mut out = self.jog(x, &dq, motor_position, None);
                out.jog_repeated = repeated;
                return out;
            }
            if let Some(Ok(r)) = init.result() {
                self.adopt_reprobed(&r.j0);
            }
            self.travel_since_measure = 0.0;
            self.reprobe = None;
            self.pending_dq = JointVector::zeros();
            self.last_marker = Some(x);
            reprobed = true;
        }

        // 1. Fold the motion since the last observation into the estimate.
        let mut update = None;
        if let Some(prev) = self.last_marker.filter(|_| !reprobed) {
            let dx = x - prev;
            let dq_s = self.pending_dq.component_div(&self.scale);
            let mut u = self.update(&self.cfg.clone(), &dq_s, &dx, rng);
            if u.skipped == Some(SkipReason::BelowNoiseFloor)
                && (self.j * dq_s).norm() > STUCK_FACTOR * self.cfg.eta_px
            {
                // The estimate predicted a clearly visible motion that did
                // not happen (a tube held by a wall): that is a measurement,
                // not noise, so it is folded in despite the noise floor.
                let mut cfg = self.cfg.clone();
                cfg.noise_floor_px = 0.0;
                u = self.update(&cfg, &dq_s, &dx, rng);
            }
            if u.skipped.is_none() && self.law.uses_null_space_step() {
                self.cond_gradient = law::update_cond_gradient(
                    &self.cond_gradient,
                    &dq_s,
                    u.cond_after - u.cond_before,
                );
            }
            self.j = u.jacobian;
            self.j_motor = self.to_motor(&self.j);
            update = Some(u);
        }
        // Motion skipped as below the noise floor is kept: small steps add
        // up to a measurable secant instead of being thrown away.
        if update.is_none_or(|u| u.skipped != Some(SkipReason::BelowNoiseFloor)) {
            self.pending_dq = JointVector::zeros();
            self.last_marker = Some(x);
        }

        let c = cond(&self.j);
        let error = (self.target - x).norm();
        let reference = reference::next_reference(&x, &self.target, self.cfg.eta_px);
        let mut out = self.idle(StepStatus::Moving, Some(x), reference, error, c, update);
        if error <= self.cfg.target_radius_px {
            out.status = StepStatus::Reached;
            return out;
        }
        if c.is_nan() || c > self.cond_hard_limit {
            out.status = StepStatus::Failed(FailReason::CondHardLimit);
            return out;
        }
        if self.steps > self.cfg.max_steps {
            out.status = StepStatus::Failed(FailReason::StepCap);
            return out;
        }

        // 2. Plan in scaled units, command in motor radians, clamp.
        let dx_d = reference::desired_displacement(&x, &reference);
        let (dq_s, gp) = if self.robust.is_some() {
            let dq_s = robust::plan_within_limits(
                &self.j,
                &dx_d,
                motor_position,
                &self.limits,
                &self.scale,
            );
            (dq_s, false)
        } else {
            law::plan_step(self.law, &self.cfg, &self.j, &dx_d, &self.cond_gradient)
        };
        let dq = dq_s.component_mul(&self.scale);
        let clamped = self.limits.clamp(motor_position, &dq);
        // Scaling to the maximum step keeps direction; only the joint limits
        // can cut it.
        let wanted = self.limits.within_max_step(&dq);
        let cut_by_limits = (clamped - wanted).norm() > 1e-12;
        let progress = (self.j * clamped.component_div(&self.scale)).dot(&dx_d)
            / dx_d.norm_squared().max(1e-12);
        let blocked = self.robust.is_some()
            && cut_by_limits
            && progress < BLOCKED_PROGRESS
            && self.travel_since_measure >= REMEASURE_TRAVEL;

        // jo-robust: the marker went against the estimate, or a joint held
        // at its limit leaves the others unable to make the step; measure J
        // afresh here (robust.rs, items 6 and 7).
        let contradicted = self
            .robust
            .as_mut()
            .is_some_and(RobustEstimator::take_contradiction);
        let reason = if contradicted {
            Some(RemeasureReason::Contradicted)
        } else {
            blocked.then_some(RemeasureReason::BlockedByLimits)
        };
        if let Some(reason) = reason {
            let mut init = JacobianInit::remeasure(&self.cfg, &self.j_motor);
            init.observe(Some(x));
            let first = init.next_move();
            let jogged = first.is_some();
            self.reprobe = Some(Reprobe { init, jogged });
            let dq = first.unwrap_or_else(JointVector::zeros);
            let mut out = self.jog(x, &dq, motor_position, update);
            out.remeasure_started = Some(reason);
            return out;
        }

        out.used_gradient_projection = gp;
        out.clamped = (clamped - dq).norm() > 1e-12;
        if clamped.norm() < self.min_dq_rad && wanted.norm() >= self.min_dq_rad {
            out.status = StepStatus::Failed(FailReason::JointLimit);
            return out;
        }
        out.dq = clamped;
        out
    }

    /// A step of jo-robust's re-measurement: jog `dq` (motor radians,
    /// clamped to the limits) with the marker at `x`.
    fn jog(
        &self,
        x: Pixel,
        dq: &JointVector,
        motor_position: &JointVector,
        update: Option<JacobianUpdate>,
    ) -> StepOutcome {
        let error = (self.target - x).norm();
        let mut out = self.idle(StepStatus::Moving, Some(x), x, error, cond(&self.j), update);
        out.dq = self.limits.clamp(motor_position, dq);
        out.clamped = (out.dq - dq).norm() > 1e-12;
        out
    }

    /// Takes the J that a re-measurement found (pixels per motor radian) and
    /// starts the Kalman state afresh on it, keeping its noise estimate.
    fn adopt_reprobed(&mut self, j0: &Jacobian) {
        self.j = j0 * Matrix3::from_diagonal(&self.scale);
        self.j_motor = *j0;
        if let Some(old) = &self.robust {
            let mut fresh = RobustEstimator::new(&self.cfg, &self.j);
            fresh.start_noise_at(old.noise_variance());
            self.robust = Some(fresh);
        }
    }

    /// One law update of the scaled estimate from scaled motion `dq_s`.
    fn update<R: Rng + ?Sized>(
        &mut self,
        cfg: &ServoConfig,
        dq_s: &JointVector,
        dx: &Pixel,
        rng: &mut R,
    ) -> JacobianUpdate {
        if self.pending_dq.norm() < self.min_dq_rad.max(f64::MIN_POSITIVE) {
            return JacobianUpdate::skipped(&self.j, cond(&self.j), SkipReason::TinyStep);
        }
        match &mut self.robust {
            Some(est) => est.update(cfg, &self.j, dq_s, dx),
            None => law::update_jacobian(self.law, cfg, &self.j, dq_s, dx, rng),
        }
    }

    fn idle(
        &self,
        status: StepStatus,
        marker: Option<Pixel>,
        reference: Pixel,
        error_px: f64,
        cond_now: f64,
        update: Option<JacobianUpdate>,
    ) -> StepOutcome {
        StepOutcome {
            status,
            dq: JointVector::zeros(),
            marker,
            target: self.target,
            reference,
            error_px,
            jacobian: self.j_motor,
            jacobian_scaled: self.j,
            cond: cond_now,
            cond_before: update.map_or(cond_now, |u| u.cond_before),
            kappa: update.map_or(0.0, |u| u.kappa),
            pso_iterations: update.map_or(0, |u| u.pso_iterations),
            update_skipped: match update {
                Some(u) => u.skipped,
                None => Some(SkipReason::TinyStep),
            },
            used_gradient_projection: false,
            clamped: false,
            remeasure_started: None,
            jog_repeated: None,
        }
    }
}
