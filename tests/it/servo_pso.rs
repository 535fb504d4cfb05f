//! The JO laws' PSO over kappa (Sec. V.C).

use ctrvs::config::{LawName, ServoConfig};
use ctrvs::servo::jacobian::{Jacobian, Pixel, broyden_update, cond};
use ctrvs::servo::law::{jo_objective, optimise_kappa, update_jacobian};
use ctrvs::units::JointVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn case(rng: &mut ChaCha8Rng) -> (Jacobian, JointVector, Pixel) {
    let j = Jacobian::from_fn(|_, _| rng.random_range(-50.0..50.0));
    let dq = JointVector::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let dx = Pixel::from_fn(|_, _| rng.random_range(-15.0..15.0));
    (j, dq, dx)
}

#[test]
fn pso_never_worse_than_the_constant_kappa_candidate() {
    let cfg = ServoConfig::default();
    let mut cases = ChaCha8Rng::seed_from_u64(11);
    for law in [LawName::JoCn, LawName::JoCnd] {
        for i in 0..300 {
            let (j, dq, dx) = case(&mut cases);
            let mut rng = ChaCha8Rng::seed_from_u64(i);
            let (k, value, _) = optimise_kappa(law, &cfg, &j, &dq, &dx, &mut rng);
            let c0 = cond(&j);
            let objective = |k: f64| {
                jo_objective(law, cond(&broyden_update(&j, &dq, &dx, k)), c0)
                    .unwrap_or(f64::INFINITY)
            };
            let candidate = objective(cfg.kappa);
            assert!(
                (cfg.kappa_min..=cfg.kappa_max).contains(&k),
                "kappa {k} outside the range"
            );
            // Recomputed directly (not through the Gram pencil) the chosen
            // kappa is no worse than the candidate, up to rounding.
            assert!(
                objective(k) <= candidate * (1.0 + 1e-9) + 1e-9,
                "{law:?} case {i}: kappa {k} objective {} > candidate {candidate} (reported {value})",
                objective(k)
            );
        }
    }
}

#[test]
fn pso_is_deterministic_for_a_seed() {
    let cfg = ServoConfig::default();
    let (j, dq, dx) = case(&mut ChaCha8Rng::seed_from_u64(3));
    let run = |seed| {
        optimise_kappa(
            LawName::JoCn,
            &cfg,
            &j,
            &dq,
            &dx,
            &mut ChaCha8Rng::seed_from_u64(seed),
        )
    };
    assert_eq!(run(42), run(42));
}

#[test]
fn pso_runs_only_when_cond_rises() {
    let cfg = ServoConfig::default();
    let j = Jacobian::new(10.0, 0.0, 0.0, 0.0, 10.0, 0.0);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    // The observed motion agrees with J: the candidate keeps cond, no PSO.
    let dq = JointVector::new(1.0, 0.5, 0.0);
    let same = update_jacobian(LawName::JoCn, &cfg, &j, &dq, &(j * dq), &mut rng);
    assert_eq!(same.pso_iterations, 0);
    assert_eq!(same.kappa, cfg.kappa);
    // The marker did not move along v at all: cond would rise, PSO runs and
    // picks a rate no worse than the candidate's.
    let dq = JointVector::new(0.0, 1.0, 0.0);
    let stuck = update_jacobian(
        LawName::JoCn,
        &cfg,
        &j,
        &dq,
        &Pixel::new(1.0, 0.0),
        &mut rng,
    );
    assert!(stuck.cond_candidate > stuck.cond_before * (1.0 + cfg.cond_rise_threshold));
    assert!(stuck.pso_iterations > 0);
    assert!(stuck.cond_after <= stuck.cond_candidate);
    assert!(stuck.pso_iterations <= cfg.pso_max_iterations);
}
