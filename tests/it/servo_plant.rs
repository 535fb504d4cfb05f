//! The servo core on the simulated plant: initialisation against a finite
//! difference Jacobian, and every law reaching the target in free space.

use ctrvs::config::{Config, LawName};
use ctrvs::servo::jacobian::{Jacobian, Pixel};
use ctrvs::servo::{JacobianInit, Outcome};
use ctrvs::sim::Plant;
use ctrvs::study::run::run_geometry;
use ctrvs::units::JointVector;

fn pixel(plant: &Plant, q: &JointVector) -> Pixel {
    let (u, v) = plant.view_at(q).pixel.unwrap_or((f64::NAN, f64::NAN));
    Pixel::new(u, v)
}

/// Central differences of the projected marker, in pixels per motor radian.
fn finite_difference(config: &Config) -> Jacobian {
    let plant = Plant::new(config);
    let map = config.joint_map();
    let q0 = plant.joints();
    let h = 1e-4;
    let cols: Vec<Pixel> = (0..3)
        .map(|i| {
            let mut d = JointVector::zeros();
            d[i] = h;
            let dj = map.joint_delta(&d);
            (pixel(&plant, &(q0 + dj)) - pixel(&plant, &(q0 - dj))) / (2.0 * h)
        })
        .collect();
    Jacobian::from_columns(&cols)
}

#[test]
fn initialisation_recovers_the_finite_difference_jacobian() {
    let config = Config::default();
    let mut plant = Plant::new(&config);
    let mut init = JacobianInit::new(&config.servo);
    let obs = |p: &mut Plant| p.noisy_observation().map(|(u, v)| Pixel::new(u, v));
    init.observe(obs(&mut plant));
    while let Some(dq) = init.next_move() {
        plant.actuate(&dq);
        init.observe(obs(&mut plant));
    }
    let r = match init.result() {
        Some(Ok(r)) => r,
        other => panic!("initialisation failed: {other:?}"),
    };
    let fd = finite_difference(&config);
    for i in 0..3 {
        let rel = (r.j0.column(i) - fd.column(i)).norm() / fd.column(i).norm();
        assert!(
            rel < 0.10,
            "column q{} off by {:.1}%: {:?} vs {:?}",
            i + 1,
            100.0 * rel,
            r.j0.column(i),
            fd.column(i)
        );
    }
    assert!(r.cond.is_finite() && r.cond >= 1.0);
}

#[test]
fn initialisation_refuses_when_a_joint_is_stuck_behind_the_noise_floor() {
    let mut config = Config::default();
    // q3 moves by a deadband-swallowed increment: the marker does not move.
    config.plant.deadband_rad = [0.0, 0.0, 1.0];
    let mut plant = Plant::new(&config);
    let mut init = JacobianInit::new(&config.servo);
    init.observe(plant.noisy_observation().map(|(u, v)| Pixel::new(u, v)));
    while let Some(dq) = init.next_move() {
        plant.actuate(&dq);
        init.observe(plant.noisy_observation().map(|(u, v)| Pixel::new(u, v)));
    }
    let msg = match init.result() {
        Some(Err(e)) => e.to_string(),
        other => panic!("expected a refusal, got {other:?}"),
    };
    assert!(msg.contains("q3"), "{msg}");
}

#[test]
fn every_law_reaches_the_target_in_free_space_without_noise() {
    let config = Config::default();
    for law in LawName::ALL {
        let r = run_geometry(&config, law, 1).unwrap_or_else(|e| panic!("{law:?}: {e}"));
        assert_eq!(
            r.metrics.outcome,
            Outcome::Reached,
            "{law:?}: {:?}",
            r.metrics
        );
        let last = r.rows.last().map(|row| row.error_px).unwrap_or(f64::NAN);
        assert!(
            last <= config.servo.target_radius_px,
            "{law:?} ended {last} px away"
        );
        assert!(r.metrics.quality > 0.9, "{law:?}: {:?}", r.metrics);
    }
}

#[test]
fn every_commanded_step_respects_the_maximum_step() {
    let mut config = Config::default();
    config.plant.noise_px = 20.0;
    let max = config.motors.max_step_rad;
    for law in LawName::ALL {
        let r = run_geometry(&config, law, 5).unwrap_or_else(|e| panic!("{law:?}: {e}"));
        for row in &r.rows {
            for (d, m) in [row.dq1, row.dq2, row.dq3].iter().zip(max) {
                assert!(d.abs() <= m + 1e-12, "{law:?} step {}: {d} > {m}", row.step);
            }
        }
    }
}

/// In the stick-slip channel, where the wall holds the tube and the laws
/// push on into a joint limit, no recorded configuration leaves the limits.
#[test]
fn joint_limits_hold_and_end_the_run_in_the_channel() {
    use rand::SeedableRng;
    let mut base = Config::default();
    base.study.confined.contact.model = ctrvs::config::ContactModel::StickSlip;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let (config, _) = ctrvs::study::scenarios::confined_config(&base, 2, &mut rng);
    let (lo, hi) = (
        config.motors.q_min_internal(),
        config.motors.q_max_internal(),
    );
    let mut saw_limit = false;
    for law in LawName::ALL {
        let r = run_geometry(&config, law, 2).unwrap_or_else(|e| panic!("{law:?}: {e}"));
        for row in &r.rows {
            let q = [row.q1, row.q2, row.q3];
            for i in 0..3 {
                assert!(
                    q[i] >= lo[i] - 1e-9 && q[i] <= hi[i] + 1e-9,
                    "{law:?} step {}: q{} = {} outside [{}, {}]",
                    row.step,
                    i + 1,
                    q[i],
                    lo[i],
                    hi[i]
                );
            }
        }
        saw_limit |= r.metrics.outcome == Outcome::Failed(ctrvs::servo::FailReason::JointLimit);
    }
    assert!(
        saw_limit,
        "the channel run should drive some law into a limit"
    );
}

/// Item 1 of issue 11: cond is computed in scaled joint units. With the
/// default scale (init_step_rad) the cond of the initial estimate differs
/// from the cond in motor radians, and a joint scale that multiplies q3 by
/// k multiplies the q3 column of the scaled estimate by k.
#[test]
fn the_cond_the_laws_see_is_the_scaled_one() {
    use ctrvs::servo::{Servo, cond};
    let config = Config::default();
    let fd = finite_difference(&config);
    let servo = Servo::new(&config, LawName::Mfvs, fd);
    let scaled = *servo.jacobian_scaled();
    assert!((servo.jacobian() - fd).norm() < 1e-12 * fd.norm());
    for i in 0..3 {
        let s = config.servo.init_step_rad[i];
        assert!((scaled.column(i) - fd.column(i) * s).norm() < 1e-9 * fd.norm());
    }
    // The motor-radian cond is dominated by the direct-drive q3 column.
    assert!(
        cond(&fd) > 3.0 * cond(&scaled),
        "motor cond {} vs scaled {}",
        cond(&fd),
        cond(&scaled)
    );
    let mut other = config.clone();
    other.servo.joint_scale_rad = [1.0, 1.0, 1.0];
    let same_as_motor = Servo::new(&other, LawName::Mfvs, fd);
    assert!((cond(same_as_motor.jacobian_scaled()) - cond(&fd)).abs() < 1e-9 * cond(&fd));
}

/// Our law reaches the target in free space under noise and is
/// deterministic for a seed.
#[test]
fn jo_robust_reaches_in_free_space_and_repeats_for_a_seed() {
    let mut config = Config::default();
    config.plant.noise_px = 5.0;
    let a = run_geometry(&config, LawName::JoRobust, 3).unwrap_or_else(|e| panic!("{e}"));
    let b = run_geometry(&config, LawName::JoRobust, 3).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(a.metrics.outcome, Outcome::Reached, "{:?}", a.metrics);
    assert_eq!(
        a.rows
            .iter()
            .map(ctrvs::study::output::step_csv_line)
            .collect::<Vec<_>>(),
        b.rows
            .iter()
            .map(ctrvs::study::output::step_csv_line)
            .collect::<Vec<_>>()
    );
}

/// The Jacobian error a study records is small where the estimate is
/// right: at the start of a noise-free free-space run, J0 from the
/// initialisation is within 10 % of the plant's true Jacobian.
#[test]
fn the_recorded_jacobian_error_starts_small_in_free_space() {
    let config = Config::default();
    let r = run_geometry(&config, LawName::Mfvs, 1).unwrap_or_else(|e| panic!("{e}"));
    let first = r.jacobian_error.first().copied().unwrap_or(f64::NAN);
    assert!(first < 0.10, "first-step Jacobian error {first}");
    assert_eq!(r.jacobian_error.len(), r.rows.len());
}

/// The true Jacobian a study judges against is the tube's, not the play's:
/// in free space, backlash larger than the probe (as in the confined
/// study, q3: 0.009 rad against a 0.005 rad probe) leaves it as it is
/// without backlash, after a move in either direction. Probed through the
/// play, one side of the central difference would not move and the column
/// would come out halved.
#[test]
fn the_true_jacobian_does_not_see_the_backlash() {
    use ctrvs::study::run::true_jacobian;
    let config = Config::default();
    let scale = config.servo.joint_scale();
    let mut played = config.clone();
    played.plant.backlash_rad = [0.4, 0.4, 0.02];
    for sign in [1.0, -1.0] {
        let step = JointVector::new(0.3, -0.3, 0.01) * sign;
        let mut free = Plant::new(&config);
        let mut loose = Plant::new(&played);
        // The same tube motion: the loose transmission first takes up half
        // its play (it starts centred), in the direction of each joint's move.
        let take_up = JointVector::from(played.plant.backlash_rad)
            .component_mul(&step.map(f64::signum))
            / 2.0;
        free.actuate(&step);
        loose.actuate(&(step + take_up));
        assert!((free.joints() - loose.joints()).norm() < 1e-9, "same start");
        let (Some(a), Some(b)) = (true_jacobian(&free, &scale), true_jacobian(&loose, &scale))
        else {
            panic!("marker out of view");
        };
        let rel = (a - b).norm() / a.norm();
        assert!(rel < 1e-9, "backlash changed the true Jacobian by {rel}");
    }
}

/// At a physical limit (singular3's start: the inner tube hidden, q2 = 0)
/// the true Jacobian is the tube's derivative on the side it can move,
/// not half of it: it agrees with the central difference taken just off
/// the limit. Without the one-sided difference the q2 column comes out
/// about halved.
#[test]
fn the_true_jacobian_at_a_physical_limit_is_the_free_sides() {
    use ctrvs::study::run::true_jacobian;
    use ctrvs::study::scenarios::singular3_config;
    let config = singular3_config(&Config::default());
    let scale = config.servo.joint_scale();
    let at_limit = Plant::new(&config);
    assert!(at_limit.joints()[1].abs() < 1e-12, "starts at the limit");
    let mut off_limit = Plant::new(&config);
    // Just off the limit: out by twice the probe (0.1 scaled unit).
    off_limit.actuate(&JointVector::new(0.0, 0.2 * scale[1], 0.0));
    assert!(off_limit.joints()[1] > 0.0);
    let (Some(a), Some(b)) = (
        true_jacobian(&at_limit, &scale),
        true_jacobian(&off_limit, &scale),
    ) else {
        panic!("marker out of view");
    };
    let (ca, cb) = (a.column(1).norm(), b.column(1).norm());
    assert!(cb > 0.0);
    let rel = (ca - cb).abs() / cb;
    assert!(
        rel < 0.1,
        "q2 column {ca} at the limit against {cb} just off it ({rel})"
    );
}

/// A tube that friction holds against a wall does not move for the short
/// probe of the local Jacobian, so its columns there come out zero; the
/// oracle's slipping Jacobian probes such a column past the break-away, as
/// long as a servo step, and sees the tube move. Draw 0 of the bending
/// channel, driven along the oracle's first step until it sticks.
#[test]
fn a_tube_held_by_friction_moves_for_a_probe_past_the_breakaway() {
    use ctrvs::config::ContactModel;
    use ctrvs::study::run::{slipping_jacobian, true_jacobian};
    use ctrvs::study::{StudyKind, StudyOptions, run_config};
    let mut base = Config::default();
    base.study.confined.contact.model = ContactModel::Bending;
    let opts = StudyOptions {
        kind: StudyKind::Confined,
        runs: 1,
        seed: 1,
        laws: vec![],
        geometry_only: true,
    };
    let (config, _) = run_config(&base, &opts, 0, 0);
    let scale = config.servo.joint_scale();
    let mut plant = Plant::new(&config);
    let step = JointVector::new(-0.55, 0.47, 0.0065);
    // Drive on until friction holds the tube so that a short probe of
    // some joint moves nothing at all.
    let held_column = |plant: &Plant| {
        let local = true_jacobian(plant, &scale).expect("marker in view");
        (0..3).find(|&i| plant.is_stuck() && local.column(i).norm() < 1e-9)
    };
    let mut steps = 0;
    let joint = loop {
        if let Some(i) = held_column(&plant) {
            break i;
        }
        assert!(steps < 100, "friction never held a joint");
        plant.actuate(&step);
        steps += 1;
    };
    let slipping = slipping_jacobian(&plant, &scale).expect("marker in view");
    let moved = slipping.column(joint).norm();
    assert!(
        moved > 1.0,
        "past the break-away q{} moves the marker only {moved} px per unit",
        joint + 1
    );
}

/// Without walls no probe is held: the slipping Jacobian is the local one.
#[test]
fn in_free_space_the_slipping_jacobian_is_the_local_one() {
    use ctrvs::study::run::{slipping_jacobian, true_jacobian};
    let config = Config::default();
    let plant = Plant::new(&config);
    let scale = config.servo.joint_scale();
    assert_eq!(
        true_jacobian(&plant, &scale),
        slipping_jacobian(&plant, &scale)
    );
}

/// The initialisation's estimate of the detection noise is for jo-robust's
/// Kalman gain; the literal laws have no use for it and ignore it.
#[test]
fn the_initialisations_noise_estimate_reaches_jo_robust_only() {
    use rand::SeedableRng;
    let config = Config::default();
    let j0 = Jacobian::new(8.69, 2.17, 98.7, -8.80, 1.98, -694.7);
    let estimates = |law, told: bool| {
        let mut servo = ctrvs::servo::Servo::new(&config, law, j0);
        if told {
            servo.assume_displacement_noise(1.0);
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut applied = JointVector::zeros();
        (0..6)
            .map(|k| {
                let k = f64::from(k);
                let marker = Pixel::new(500.0 - 7.0 * k, 400.0 - 3.0 * k + 2.0 * (-1.0f64).powf(k));
                let out = servo.step(Some(marker), &applied, &JointVector::zeros(), &mut rng);
                applied = out.dq;
                out.jacobian
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(
        estimates(LawName::Mfvs, false),
        estimates(LawName::Mfvs, true)
    );
    assert_ne!(
        estimates(LawName::JoRobust, false),
        estimates(LawName::JoRobust, true)
    );
}

/// Drives `law` from `j0` on the noise-free default plant (free space):
/// every commanded increment and the outcome.
fn drive_from(law: LawName, j0: Jacobian) -> (Vec<JointVector>, Option<ctrvs::servo::StepStatus>) {
    drive_with(&Config::default(), law, j0)
}

/// [`drive_from`] with `config`.
fn drive_with(
    config: &Config,
    law: LawName,
    j0: Jacobian,
) -> (Vec<JointVector>, Option<ctrvs::servo::StepStatus>) {
    use rand::SeedableRng;
    let config = config.clone();
    let mut plant = Plant::new(&config);
    let mut servo = ctrvs::servo::Servo::new(&config, law, j0);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut applied = JointVector::zeros();
    let mut moves = Vec::new();
    for _ in 0..=config.servo.max_steps {
        let marker = plant.view().pixel.map(|(u, v)| Pixel::new(u, v));
        let out = servo.step(marker, &applied, &plant.motor_position(), &mut rng);
        if !matches!(out.status, ctrvs::servo::StepStatus::Moving) {
            return (moves, Some(out.status));
        }
        plant.actuate(&out.dq);
        applied = out.dq;
        moves.push(out.dq);
    }
    (moves, None)
}

/// Where the jogs of Eq. 7 start in `moves`: each joint alone out by
/// `init_step_rad` and back, in joint order.
fn jogs_at(moves: &[JointVector]) -> Option<usize> {
    let step = JointVector::from(Config::default().servo.init_step_rad);
    let jogs: Vec<JointVector> = (0..3)
        .flat_map(|i| {
            let mut d = JointVector::zeros();
            d[i] = step[i];
            [d, -d]
        })
        .collect();
    moves
        .windows(jogs.len())
        .position(|w| w.iter().zip(&jogs).all(|(a, b)| (a - b).norm() < 1e-12))
}

/// jo-robust re-measures its Jacobian by Eq. 7's jogs when the marker goes
/// against its prediction. From a J0 whose q1 column has the wrong sign it
/// jogs each joint out and back at the pose where the contradiction showed,
/// takes the Jacobian measured there and reaches the target; the literal
/// laws never jog.
#[test]
fn jo_robust_re_measures_a_jacobian_that_the_marker_contradicts() {
    let config = Config::default();
    let truth = finite_difference(&config);
    let mut wrong = truth;
    wrong.set_column(0, &(-truth.column(0)));
    let (moves, end) = drive_from(LawName::JoRobust, wrong);
    let at = jogs_at(&moves).expect("jo-robust never jogged");
    assert!(at > 0, "the jogs come after a contradiction, not at once");
    assert_eq!(end, Some(ctrvs::servo::StepStatus::Reached));
    for law in [LawName::Mfvs, LawName::JoCn] {
        let (moves, _) = drive_from(law, wrong);
        assert_eq!(jogs_at(&moves), None, "{law:?} jogged");
    }
}

/// With several frames per pose the re-measurement waits at each pose
/// (steps without motion) as the initialisation does, and still jogs and
/// reaches the target.
#[test]
fn jo_robust_re_measures_with_several_frames_per_pose() {
    let mut config = Config::default();
    config.servo.init_frames_per_pose = 3;
    let truth = finite_difference(&config);
    let mut wrong = truth;
    wrong.set_column(0, &(-truth.column(0)));
    let (moves, end) = drive_with(&config, LawName::JoRobust, wrong);
    let start = jogs_at(
        &moves
            .iter()
            .copied()
            .filter(|m| m.norm() > 0.0)
            .collect::<Vec<_>>(),
    );
    assert!(start.is_some(), "no jogs");
    let waits = moves
        .windows(2)
        .filter(|w| w[0].norm() > 0.0 && w[1].norm() == 0.0)
        .count();
    assert!(
        waits >= 6,
        "the jogs did not wait at their poses ({waits} waits)"
    );
    assert_eq!(end, Some(ctrvs::servo::StepStatus::Reached));
}

/// Where friction holds the tube against the channel's wall for a whole jog
/// (q1's break-away 20 % above the default), jo-robust's re-measurement
/// says that it repeats the jog, and makes it at twice the length.
#[test]
fn jo_robust_says_it_repeats_a_jog_that_friction_held_and_makes_it_twice_as_long() {
    use rand::SeedableRng;
    let mut base = Config::default();
    base.study.confined.contact.model = ctrvs::config::ContactModel::Bending;
    base.study.confined.contact.breakaway[0] = 1.2;
    let step = base.servo.init_step_rad[0];
    let mut repeats = 0;
    for draw in 0..6u64 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(draw);
        let (config, _) = ctrvs::study::scenarios::confined_config(&base, draw, &mut rng);
        let mut plant = Plant::new(&config);
        let mut servo =
            ctrvs::servo::Servo::new(&config, LawName::JoRobust, finite_difference(&config));
        let mut applied = JointVector::zeros();
        for _ in 0..=config.servo.max_steps {
            let marker = plant.view().pixel.map(|(u, v)| Pixel::new(u, v));
            let out = servo.step(marker, &applied, &plant.motor_position(), &mut rng);
            if !matches!(out.status, ctrvs::servo::StepStatus::Moving) {
                break;
            }
            if let Some((joint, factor)) = out.jog_repeated {
                repeats += 1;
                assert_eq!((joint, factor), (0, 2.0));
                assert!(
                    (out.dq[0] - 2.0 * step).abs() < 1e-12 && out.dq[1] == 0.0 && out.dq[2] == 0.0,
                    "the repeated jog is q1 alone at twice the length: {}",
                    out.dq
                );
            }
            plant.actuate(&out.dq);
            applied = out.dq;
        }
    }
    assert!(repeats > 0, "no jog was held in 6 draws");
}

/// Drives `law` from `j0` on a linear stand-in for the plant, `x = start +
/// truth (m - m0)` in pixels per motor radian, from the motor position
/// `m0`: every commanded increment, why each re-measurement of J started,
/// and the outcome.
fn drive_linear(
    law: LawName,
    j0: Jacobian,
    truth: Jacobian,
    start: Pixel,
    m0: JointVector,
) -> (
    Vec<JointVector>,
    Vec<ctrvs::servo::RemeasureReason>,
    Option<ctrvs::servo::StepStatus>,
) {
    use rand::SeedableRng;
    let config = Config::default();
    let mut servo = ctrvs::servo::Servo::new(&config, law, j0);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let (mut m, mut applied) = (m0, JointVector::zeros());
    let (mut moves, mut reasons) = (Vec::new(), Vec::new());
    for _ in 0..=config.servo.max_steps {
        let marker = start + truth * (m - m0);
        let out = servo.step(Some(marker), &applied, &m, &mut rng);
        reasons.extend(out.remeasure_started);
        if !matches!(out.status, ctrvs::servo::StepStatus::Moving) {
            return (moves, reasons, Some(out.status));
        }
        m += out.dq;
        applied = out.dq;
        moves.push(out.dq);
    }
    (moves, reasons, None)
}

/// The inner tube hidden at its lower limit (singular3): an estimate that
/// says retracting it would help (its column measured wrong in sign, as
/// the detection noise can make a one-sided jog) leaves q1 to do the work;
/// when q1 reaches its limit too, q3 alone cannot make the step. jo-robust
/// then measures J afresh where it is, finds that extending the tube
/// helps, and reaches the target; the same estimate without the
/// re-measurement ends at the joint limit (MFVS here).
#[test]
fn jo_robust_re_measures_when_the_joint_limits_leave_the_step_unmade() {
    let config = Config::default();
    let lim = config.motors.step_limits();
    let lower = lim.map.motor_from_joint(&lim.q_min);
    // q1 five motor radians above its lower limit, q2 at it.
    let m0 = JointVector::new(lower[0] + 5.0, lower[1], 0.0);
    let toward_target = Pixel::new(-1.0, -1.0);
    // Retracting q1 or extending q2 moves the marker towards the target;
    // q3 moves it across.
    let truth = Jacobian::from_columns(&[
        -0.5 * toward_target,
        6.0 * toward_target,
        Pixel::new(-20.0, 20.0),
    ]);
    let mut wrong = truth;
    wrong.set_column(1, &(-truth.column(1)));
    let start = Pixel::new(400.0, 320.0);
    let (moves, reasons, end) = drive_linear(LawName::JoRobust, wrong, truth, start, m0);
    let at = jogs_at(&moves).expect("jo-robust never re-measured");
    assert_eq!(
        reasons,
        [ctrvs::servo::RemeasureReason::BlockedByLimits],
        "one re-measurement, for the limits"
    );
    // Not at once (J0 was just measured), but where the limit cuts q1's
    // step: within one maximum step (2 motor rad) of it.
    let q1_travel: f64 = moves[..at].iter().map(|dq| dq[0]).sum();
    assert!(
        (-5.0..=-3.0).contains(&q1_travel),
        "re-measured with q1 {q1_travel} motor rad from its start"
    );
    assert_eq!(end, Some(ctrvs::servo::StepStatus::Reached));
    let (moves, _, end) = drive_linear(LawName::Mfvs, wrong, truth, start, m0);
    assert_eq!(jogs_at(&moves), None, "MFVS jogged");
    assert_eq!(
        end,
        Some(ctrvs::servo::StepStatus::Failed(
            ctrvs::servo::FailReason::JointLimit
        ))
    );
}
