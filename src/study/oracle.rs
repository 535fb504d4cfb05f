//! The oracle of a scenario: Eq. 5's reference steps and Eq. 6's
//! pseudo-inverse step given the plant's **true** Jacobian at every step
//! instead of an estimate. Does it reach the target?
//!
//! Why: every law of the paper is Eq. 6 on some estimate of J. Where the
//! oracle fails, the way the reference takes (straight at the target in
//! the image) is blocked: a wall holds the tube, or a joint limit is on
//! the way. A law failing there says little about the law. The
//! feasibility search ([`super::feasibility`]) proves a target
//! *reachable*; the oracle says whether it is reachable *by servoing
//! along the reference*. It is not a strict upper bound: a law with a
//! wrong estimate goes another way, and now and then that way is open.
//! Judging only, like the feasibility search: no law sees it, and it
//! needs the plant, so it exists in simulation only.
//!
//! The true Jacobian it plans on is the one over a step, not an
//! infinitesimal one ([`super::run::slipping_jacobian`]): where friction
//! holds the tube against a wall, a short probe does not move it and the
//! local Jacobian is zero, though the next step, longer than the
//! friction's break-away, moves it. Planning on the local one, the oracle
//! stopped on that zero in most draws of the bending channel, whose way
//! is open (2026-12-22; `study_oracle.rs`).
//!
//! It observes the marker as the geometry-only laws do (the projected
//! marker plus the study's detection noise), also in a full-pipeline
//! study, and stops as they do: target reached, joint limit, marker lost
//! for `safety.marker_lost_frames` steps, or `servo.max_steps`. It needs
//! no initialisation and has no cond limit: the true Jacobian of a tube
//! pressed into a wall *is* singular, and Eq. 6 still moves the free
//! joints.

use crate::config::Config;
use crate::hw::{AtJointLimit, LimitedMotors, MockRig, Motors};
use crate::servo::jacobian::pseudo_inverse;
use crate::servo::reference::{desired_displacement, next_reference};
use crate::servo::{FailReason, Outcome, Pixel};
use crate::units::JointVector;

use super::run::{GeometryOnly, grab, joints, slipping_jacobian};

/// One oracle run on a fresh mock rig built from `config`.
pub fn run_oracle(config: &Config) -> anyhow::Result<Outcome> {
    let rig = MockRig::new(config);
    let limits = config.motors.step_limits();
    let mut motors = LimitedMotors::new(rig.motors(), limits.clone(), AtJointLimit::Clamp);
    let mut camera = rig.geometry_camera(config);
    let servo = &config.servo;
    let scale = servo.joint_scale();
    let target = Pixel::new(servo.target_px[0], servo.target_px[1]);
    let mut lost = 0;
    for _ in 0..=servo.max_steps {
        let (marker, _, _) = grab(&mut camera, &mut GeometryOnly)?;
        let Some(x) = marker else {
            lost += 1;
            if lost >= config.safety.marker_lost_frames {
                return Ok(Outcome::Failed(FailReason::MarkerLost));
            }
            continue;
        };
        lost = 0;
        if (target - x).norm() <= servo.target_radius_px {
            return Ok(Outcome::Reached);
        }
        // A probe of the true Jacobian that takes the marker out of view
        // (at the view's edge) leaves the oracle without a plan.
        let Some(truth) = slipping_jacobian(&rig.plant(), &scale) else {
            return Ok(Outcome::Failed(FailReason::MarkerLost));
        };
        let reference = next_reference(&x, &target, servo.eta_px);
        let dq_scaled: JointVector = pseudo_inverse(&truth) * desired_displacement(&x, &reference);
        let dq = dq_scaled.component_mul(&scale);
        let (position, _) = joints(&mut motors, &limits)?;
        let clamped = limits.clamp(&position, &dq);
        let wanted = limits.within_max_step(&dq);
        if clamped.norm() < servo.min_dq_rad && wanted.norm() >= servo.min_dq_rad {
            return Ok(Outcome::Failed(FailReason::JointLimit));
        }
        if clamped.iter().any(|v| *v != 0.0) {
            motors.start_move(&clamped)?;
        }
    }
    Ok(Outcome::Failed(FailReason::StepCap))
}
