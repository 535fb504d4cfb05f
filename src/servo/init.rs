//! Jacobian initialisation (Eq. 7) as a state machine the caller drives one
//! move at a time: each actuator alone moves out by `servo.init_step_rad`
//! and back; column i of J0 is the marker displacement per motor radian,
//! averaged over the out and the back leg (which halves the noise and
//! cancels a slow drift of the target). At each of the seven poses the
//! marker is the mean of `servo.init_frames_per_pose` observations: the
//! robot stands still there, so averaging costs frames, not motion, and
//! detection noise comparable to a jog's motion no longer decides J0.
//!
//! A re-measurement during servoing ([`JacobianInit::remeasure`],
//! `jo-robust`'s item 6 in robust.rs) differs in one way: a jog that leaves
//! the marker still is repeated at twice the length, up to
//! [`REMEASURE_MAX_JOG`] times the first, and a joint that still moves nothing keeps
//! the servo's previous column instead of refusing the whole measurement.
//! Why: there the tube may be pressed against a wall, where friction holds
//! it for any jog shorter than its break-away; a refusal left the servo on
//! the very estimate the marker had just contradicted.
//!
//! ```text
//! while init.wants_observation() { init.observe(marker); }   // the base pose
//! while let Some(dq) = init.next_move() {
//!     let applied = move(dq);
//!     init.observe_applied(&applied, marker);  // or observe(marker)
//!     while init.wants_observation() { init.observe(next_marker); }
//! }
//! match init.result() { Some(Ok(r)) => r.j0, Some(Err(why)) => ..., None => unreachable }
//! ```

use super::jacobian::{Jacobian, Pixel, cond};
use crate::config::ServoConfig;
use crate::units::{JOINT_NAMES, JointVector};

/// The longest jog of a re-measurement, in `init_step_rad`s: a jog that
/// left the marker still is doubled up to this (two doublings), within the
/// step limit.
pub const REMEASURE_MAX_JOG: f64 = 4.0;

/// J0 and its condition number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitResult {
    /// Pixels per motor radian.
    pub j0: Jacobian,
    /// cond of J0 in scaled joint units (`ServoConfig::joint_scale`), the
    /// cond the laws work with.
    pub cond: f64,
    /// Variance of one axis of an observed displacement, px^2, from how far
    /// the marker came back after each joint's out-and-back: with the
    /// joint back where it was, the difference of the two observations is
    /// the detection noise of a displacement (plus any backlash, which
    /// only makes it larger), scaled to single frames when poses average
    /// several. `jo-robust` starts its noise estimate here.
    pub displacement_noise_px2: f64,
}

/// Why initialisation refused to produce a J0.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InitRefusal {
    #[error("marker not detected {when}")]
    MarkerLost { when: String },
    #[error(
        "moving {joint} by {step_rad:.3} rad moved the marker only {moved_px:.2} px \
         (noise floor {floor_px} px): that joint cannot be estimated here"
    )]
    NoMotion {
        joint: &'static str,
        step_rad: f64,
        moved_px: f64,
        floor_px: f64,
    },
    #[error("{0}")]
    OutOfOrder(String),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Waiting for the base observation.
    Base,
    /// Move joint i out is due.
    Out(usize),
    /// Waiting for the observation after moving joint i out.
    SeenOut(usize),
    /// Move joint i back is due.
    Back(usize),
    /// Waiting for the observation after moving joint i back.
    SeenBack(usize),
    Finished,
}

/// The initialisation state machine.
#[derive(Debug, Clone)]
pub struct JacobianInit {
    step_rad: JointVector,
    /// Motor radians per scaled unit, for the cond of the result.
    scale: JointVector,
    noise_floor_px: f64,
    frames_per_pose: usize,
    /// Frames without a marker waited through at a pose (`init_missed_frames`).
    missed_allowed: usize,
    /// Frames without a marker since the last one with it.
    missed: usize,
    /// Sum and count of the observations at the current pose.
    pose_sum: Pixel,
    pose_frames: usize,
    phase: Phase,
    before: Pixel,
    out: Pixel,
    applied_out: f64,
    applied_back: f64,
    columns: [Pixel; 3],
    /// Sum of |back - before|^2 over the joints done, px^2.
    returned_sq: f64,
    /// Re-measurement only: the servo's estimate (pixels per motor radian),
    /// whose column a joint keeps when no jog moves the marker.
    previous: Option<Jacobian>,
    /// The current joint's jog, in `init_step_rad`s (doubled on a retry).
    jog_factor: f64,
    /// A jog to be repeated longer: (joint, new length in `init_step_rad`s).
    repeated: Option<(usize, f64)>,
    result: Option<Result<InitResult, InitRefusal>>,
}

impl JacobianInit {
    pub fn new(cfg: &ServoConfig) -> Self {
        Self {
            step_rad: JointVector::from(cfg.init_step_rad),
            scale: cfg.joint_scale(),
            noise_floor_px: cfg.noise_floor_px,
            frames_per_pose: cfg.init_frames_per_pose.max(1),
            missed_allowed: cfg.init_missed_frames,
            missed: 0,
            pose_sum: Pixel::zeros(),
            pose_frames: 0,
            phase: Phase::Base,
            before: Pixel::zeros(),
            out: Pixel::zeros(),
            applied_out: 0.0,
            applied_back: 0.0,
            columns: [Pixel::zeros(); 3],
            returned_sq: 0.0,
            previous: None,
            jog_factor: 1.0,
            repeated: None,
            result: None,
        }
    }

    /// A re-measurement at the current pose while servoing, `previous`
    /// being the servo's estimate (pixels per motor radian): see the module
    /// doc for how it differs from the initialisation.
    pub fn remeasure(cfg: &ServoConfig, previous: &Jacobian) -> Self {
        Self {
            previous: Some(*previous),
            ..Self::new(cfg)
        }
    }

    /// The next move to make, or `None` when an observation is due or the
    /// procedure is over. Calling it marks the move as issued.
    pub fn next_move(&mut self) -> Option<JointVector> {
        match self.phase {
            Phase::Out(i) => {
                self.phase = Phase::SeenOut(i);
                let mut dq = JointVector::zeros();
                dq[i] = self.step_rad[i] * self.jog_factor;
                self.applied_out = dq[i];
                Some(dq)
            }
            Phase::Back(i) => {
                self.phase = Phase::SeenBack(i);
                let mut dq = JointVector::zeros();
                dq[i] = -self.applied_out;
                self.applied_back = dq[i];
                Some(dq)
            }
            _ => None,
        }
    }

    /// Whether an observation is expected now (`init_frames_per_pose` of
    /// them at each pose).
    pub fn wants_observation(&self) -> bool {
        matches!(
            self.phase,
            Phase::Base | Phase::SeenOut(_) | Phase::SeenBack(_)
        )
    }

    /// Feeds the observation after the last move (or the base observation),
    /// assuming the move went out exactly as asked.
    pub fn observe(&mut self, marker: Option<Pixel>) {
        self.observe_inner(None, marker);
    }

    /// Like [`observe`](Self::observe), with the increment the motors really
    /// executed (a limit may have cut it).
    pub fn observe_applied(&mut self, applied: &JointVector, marker: Option<Pixel>) {
        self.observe_inner(Some(*applied), marker);
    }

    fn observe_inner(&mut self, applied: Option<JointVector>, marker: Option<Pixel>) {
        if self.phase == Phase::Finished {
            return;
        }
        // The move went out whether or not this frame shows the marker.
        match (self.phase, applied) {
            (Phase::Out(_) | Phase::Back(_), _) => {
                return self.finish(Err(InitRefusal::OutOfOrder(
                    "an observation arrived before the due move was issued".into(),
                )));
            }
            (Phase::SeenOut(i), Some(a)) => self.applied_out = a[i],
            (Phase::SeenBack(i), Some(a)) => self.applied_back = a[i],
            _ => {}
        }
        let Some(x) = marker.filter(|m| m.iter().all(|v| v.is_finite())) else {
            self.missed += 1;
            if self.missed <= self.missed_allowed {
                // Still at this pose: the next frame may show it.
                return;
            }
            let pose = match self.phase {
                Phase::SeenOut(i) => format!("after moving {}", JOINT_NAMES[i]),
                Phase::SeenBack(i) => format!("after moving {} back", JOINT_NAMES[i]),
                _ => "before initialisation".to_string(),
            };
            let when = match self.missed {
                1 => pose,
                n => format!("{pose} ({n} frames in a row)"),
            };
            return self.finish(Err(InitRefusal::MarkerLost { when }));
        };
        self.missed = 0;
        self.pose_sum += x;
        self.pose_frames += 1;
        if self.pose_frames < self.frames_per_pose {
            return;
        }
        let x = self.pose_sum / self.pose_frames as f64;
        self.pose_sum = Pixel::zeros();
        self.pose_frames = 0;
        match self.phase {
            Phase::Base => {
                self.before = x;
                self.phase = Phase::Out(0);
            }
            Phase::SeenOut(i) => {
                self.out = x;
                self.phase = Phase::Back(i);
            }
            Phase::SeenBack(i) => {
                let d_out = self.out - self.before;
                let d_back = self.out - x;
                let moved = 0.5 * (d_out.norm() + d_back.norm());
                let jogged = self.applied_out.abs() >= f64::EPSILON
                    && self.applied_back.abs() >= f64::EPSILON;
                let column = if moved >= self.noise_floor_px && jogged {
                    0.5 * (d_out / self.applied_out - d_back / self.applied_back)
                } else if jogged && self.previous.is_some() && self.jog_factor < REMEASURE_MAX_JOG {
                    self.jog_factor *= 2.0;
                    self.repeated = Some((i, self.jog_factor));
                    self.before = x;
                    self.phase = Phase::Out(i);
                    return;
                } else if let Some(previous) = self.previous {
                    previous.column(i).into_owned()
                } else {
                    return self.finish(Err(InitRefusal::NoMotion {
                        joint: JOINT_NAMES[i],
                        step_rad: self.applied_out,
                        moved_px: moved,
                        floor_px: self.noise_floor_px,
                    }));
                };
                self.columns[i] = column;
                self.returned_sq += (x - self.before).norm_squared();
                self.before = x;
                // The next joint starts again at one jog.
                self.jog_factor = 1.0;
                if i + 1 < 3 {
                    self.phase = Phase::Out(i + 1);
                } else {
                    let j0 = Jacobian::from_columns(&self.columns);
                    let c = cond(&(j0 * nalgebra::Matrix3::from_diagonal(&self.scale)));
                    self.finish(Ok(InitResult {
                        j0,
                        cond: c,
                        // Three joints, two axes each; a pose's mean of N
                        // frames has 1/N of one frame's noise variance, and
                        // the servo sees single frames.
                        displacement_noise_px2: self.returned_sq / 6.0
                            * self.frames_per_pose as f64,
                    }));
                }
            }
            Phase::Out(_) | Phase::Back(_) | Phase::Finished => {}
        }
    }

    fn finish(&mut self, r: Result<InitResult, InitRefusal>) {
        self.phase = Phase::Finished;
        self.result = Some(r);
    }

    /// The joint whose jog (of a re-measurement) left the marker still and
    /// is made again longer, with its new length in `init_step_rad`s; once
    /// per repeat, so an operator can be told why a joint moves further.
    pub fn take_repeated(&mut self) -> Option<(usize, f64)> {
        self.repeated.take()
    }

    /// `None` while running; then J0 or the refusal.
    pub fn result(&self) -> Option<Result<InitResult, InitRefusal>> {
        self.result.clone()
    }

    /// Moves made so far / total moves (6), for a progress display.
    pub fn progress(&self) -> (usize, usize) {
        let done = match self.phase {
            Phase::Base | Phase::Out(0) => 0,
            Phase::SeenOut(i) | Phase::Back(i) => 2 * i + 1,
            Phase::SeenBack(i) => 2 * i + 2,
            Phase::Out(i) => 2 * i,
            Phase::Finished => 6,
        };
        (done, 6)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A linear "plant": marker = J * q, plus `noise(frame index)`; returns
    /// the result and the number of observations fed.
    fn drive_with(
        cfg: &ServoConfig,
        j: &Jacobian,
        noise: impl Fn(usize) -> Pixel,
    ) -> (Option<Result<InitResult, InitRefusal>>, usize) {
        let mut init = JacobianInit::new(cfg);
        let mut q = JointVector::zeros();
        let mut k = 0;
        loop {
            while init.wants_observation() {
                init.observe(Some(j * q + noise(k)));
                k += 1;
            }
            let Some(dq) = init.next_move() else { break };
            q += dq;
        }
        (init.result(), k)
    }

    fn drive(
        j: &Jacobian,
        noise: impl Fn(usize) -> Pixel,
    ) -> Option<Result<InitResult, InitRefusal>> {
        drive_with(&ServoConfig::default(), j, noise).0
    }

    fn j0_error(r: Option<Result<InitResult, InitRefusal>>, j: &Jacobian) -> f64 {
        match r {
            Some(Ok(r)) => (r.j0 - j).norm(),
            other => panic!("expected a J0, got {other:?}"),
        }
    }

    #[test]
    fn averages_the_frames_of_each_pose() {
        let j = Jacobian::new(10.0, -3.0, 40.0, 2.0, 8.0, -60.0);
        // Detection noise that flips sign every frame: two frames per pose
        // cancel it, one frame per pose does not.
        let flip = |k: usize| Pixel::new(3.0, -2.0) * if k.is_multiple_of(2) { 1.0 } else { -1.0 };
        let one = ServoConfig::default();
        let two = ServoConfig {
            init_frames_per_pose: 2,
            ..ServoConfig::default()
        };
        assert!(j0_error(drive_with(&one, &j, flip).0, &j) > 1.0);
        assert!(j0_error(drive_with(&two, &j, flip).0, &j) < 1e-9);
    }

    #[test]
    fn the_returns_measure_the_displacement_noise() {
        let j = Jacobian::new(10.0, -3.0, 40.0, 2.0, 8.0, -60.0);
        let estimate = |noise: &dyn Fn(usize) -> Pixel| match drive(&j, noise) {
            Some(Ok(r)) => r.displacement_noise_px2,
            other => panic!("expected a J0, got {other:?}"),
        };
        assert_eq!(estimate(&|_| Pixel::zeros()), 0.0);
        // Only the base observation is off, by 5 px: the first joint comes
        // back 5 px from it, the other two come back where they left.
        let base_off = |k: usize| {
            if k == 0 {
                Pixel::new(3.0, 4.0)
            } else {
                Pixel::zeros()
            }
        };
        assert!((estimate(&base_off) - 25.0 / 6.0).abs() < 1e-9);
        // Two frames per pose, the first one off: the base pose's mean is
        // off by half as much, a quarter of the variance, and the estimate
        // is scaled back to one frame (x 2).
        let two = ServoConfig {
            init_frames_per_pose: 2,
            ..ServoConfig::default()
        };
        match drive_with(&two, &j, base_off).0 {
            Some(Ok(r)) => assert!((r.displacement_noise_px2 - 2.0 * 6.25 / 6.0).abs() < 1e-9),
            other => panic!("expected a J0, got {other:?}"),
        }
    }

    #[test]
    fn asks_for_frames_per_pose_observations_at_each_of_the_seven_poses() {
        let j = Jacobian::new(10.0, -3.0, 40.0, 2.0, 8.0, -60.0);
        for frames in [1, 3, 5] {
            let cfg = ServoConfig {
                init_frames_per_pose: frames,
                ..ServoConfig::default()
            };
            let (r, fed) = drive_with(&cfg, &j, |_| Pixel::zeros());
            assert!(matches!(r, Some(Ok(_))), "{r:?}");
            assert_eq!(fed, 7 * frames);
        }
    }

    #[test]
    fn recovers_a_linear_map() {
        let j = Jacobian::new(10.0, -3.0, 40.0, 2.0, 8.0, -60.0);
        let r = drive(&j, |_| Pixel::zeros());
        let r = r.and_then(Result::ok).map(|r| r.j0).unwrap_or_default();
        assert!((r - j).norm() < 1e-9);
    }

    #[test]
    fn refuses_a_dead_joint() {
        let j = Jacobian::new(10.0, 0.0, 40.0, 2.0, 0.0, -60.0);
        match drive(&j, |_| Pixel::zeros()) {
            Some(Err(InitRefusal::NoMotion { joint, .. })) => assert_eq!(joint, "q2"),
            other => panic!("expected a refusal, got {other:?}"),
        }
    }

    /// Drives `init` on a plant whose joint 0 is held by friction: the tube
    /// follows the drive on that joint only once the drive is more than
    /// `band` motor radians away from it, and then all the way; the marker
    /// is `j` times the tube's position.
    fn drive_held(
        mut init: JacobianInit,
        j: &Jacobian,
        band: f64,
    ) -> Option<Result<InitResult, InitRefusal>> {
        let (mut drive, mut tube) = (JointVector::zeros(), JointVector::zeros());
        loop {
            while init.wants_observation() {
                init.observe(Some(j * tube));
            }
            let Some(dq) = init.next_move() else { break };
            drive += dq;
            tube[1] = drive[1];
            tube[2] = drive[2];
            if (drive[0] - tube[0]).abs() > band {
                tube[0] = drive[0];
            }
        }
        init.result()
    }

    #[test]
    fn a_remeasure_doubles_a_jog_that_friction_holds() {
        let cfg = ServoConfig::default();
        let j = Jacobian::new(10.0, -3.0, 40.0, 2.0, 8.0, -60.0);
        let previous = Jacobian::new(-10.0, 3.0, 0.0, 5.0, 1.0, -20.0);
        let band = 1.5 * cfg.init_step_rad[0];
        match drive_held(JacobianInit::new(&cfg), &j, band) {
            Some(Err(InitRefusal::NoMotion { joint, .. })) => assert_eq!(joint, "q1"),
            other => panic!("the initialisation refuses, got {other:?}"),
        }
        let r = drive_held(JacobianInit::remeasure(&cfg, &previous), &j, band);
        assert!(j0_error(r, &j) < 1e-9, "the doubled jog measures q1");
    }

    #[test]
    fn a_remeasure_keeps_the_previous_column_of_a_joint_that_never_moves() {
        let cfg = ServoConfig::default();
        let j = Jacobian::new(10.0, -3.0, 40.0, 2.0, 8.0, -60.0);
        let previous = Jacobian::new(-10.0, 3.0, 0.0, 5.0, 1.0, -20.0);
        let band = 2.0 * REMEASURE_MAX_JOG * cfg.init_step_rad[0];
        let r = drive_held(JacobianInit::remeasure(&cfg, &previous), &j, band);
        let mut expected = j;
        expected.set_column(0, &previous.column(0));
        assert!(j0_error(r, &expected) < 1e-9);
    }

    #[test]
    fn refuses_when_marker_lost() {
        let cfg = ServoConfig::default();
        let mut init = JacobianInit::new(&cfg);
        init.observe(Some(Pixel::new(1.0, 1.0)));
        assert!(init.next_move().is_some());
        for _ in 0..cfg.init_missed_frames {
            init.observe(None);
            assert!(init.result().is_none() && init.wants_observation());
        }
        init.observe(None);
        let frames = cfg.init_missed_frames + 1;
        assert_eq!(
            init.result().and_then(Result::err).map(|e| e.to_string()),
            Some(format!(
                "marker not detected after moving q1 ({frames} frames in a row)"
            ))
        );
        assert!(init.next_move().is_none());
    }

    #[test]
    fn a_frame_without_the_marker_at_a_pose_is_waited_through() {
        // Every pose's first frame misses the marker: J0 is the one of a
        // run without misses, the applied move kept from the missed frame.
        let cfg = ServoConfig::default();
        let j = Jacobian::new(10.0, -3.0, 40.0, 2.0, 8.0, -60.0);
        let at = |q: &JointVector| Pixel::new(100.0, 100.0) + j * q;
        let mut clean = JacobianInit::new(&cfg);
        let mut missing = JacobianInit::new(&cfg);
        let mut q = JointVector::zeros();
        clean.observe(Some(at(&q)));
        missing.observe(None);
        missing.observe(Some(at(&q)));
        while let (Some(dq), Some(dq_missing)) = (clean.next_move(), missing.next_move()) {
            assert_eq!(dq, dq_missing);
            q += dq;
            clean.observe_applied(&dq, Some(at(&q)));
            missing.observe_applied(&dq, None);
            assert!(missing.wants_observation(), "waits at the pose");
            missing.observe(Some(at(&q)));
        }
        let (a, b) = (clean.result(), missing.result());
        assert!(matches!(a, Some(Ok(_))), "{a:?}");
        assert_eq!(a, b);
    }

    #[test]
    fn with_no_missed_frames_allowed_the_first_miss_refuses() {
        let cfg = ServoConfig {
            init_missed_frames: 0,
            ..ServoConfig::default()
        };
        let mut init = JacobianInit::new(&cfg);
        init.observe(None);
        assert_eq!(
            init.result().and_then(Result::err).map(|e| e.to_string()),
            Some("marker not detected before initialisation".to_string())
        );
    }
}
