//! Servo-core timing targets (issue 4): one PSO optimisation <= 100 us
//! median; one control step of any law (detection excluded) <= 200 us p99.
//! Run with `cargo bench --bench servo` (release).

use criterion::{Criterion, criterion_group, criterion_main};
use ctrvs::config::{Config, LawName, ServoConfig};
use ctrvs::servo::Servo;
use ctrvs::servo::jacobian::{Jacobian, Pixel};
use ctrvs::servo::law::optimise_kappa;
use ctrvs::units::JointVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

/// The Table 2 start's J0 (pixels per motor radian) and a motion that makes
/// cond rise (the marker did not follow q2), so the PSO runs.
fn rising_case() -> (Jacobian, JointVector, Pixel) {
    let j = Jacobian::new(8.69, 2.17, 98.7, -8.80, 1.98, -694.7);
    let dq = JointVector::new(-0.49, 0.46, 0.01);
    let dx = Pixel::new(-3.0, -9.0);
    (j, dq, dx)
}

fn pso(c: &mut Criterion) {
    let cfg = ServoConfig::default();
    let (j, dq, dx) = rising_case();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    c.bench_function("pso_optimise_kappa_jo_cn", |b| {
        b.iter(|| optimise_kappa(LawName::JoCn, &cfg, black_box(&j), &dq, &dx, &mut rng))
    });
    c.bench_function("pso_optimise_kappa_jo_cnd", |b| {
        b.iter(|| optimise_kappa(LawName::JoCnd, &cfg, black_box(&j), &dq, &dx, &mut rng))
    });
}

fn control_step(c: &mut Criterion) {
    let config = Config::default();
    let (j, dq, _) = rising_case();
    for law in LawName::ALL {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut servo = Servo::new(&config, law, j);
        let pos = JointVector::zeros();
        // Prime with one observation so every step updates the Jacobian.
        servo.step(
            Some(Pixel::new(500.0, 400.0)),
            &JointVector::zeros(),
            &pos,
            &mut rng,
        );
        // An observation that makes cond rise, so the JO laws run their
        // PSO in every measured step (the worst case the p99 target is about).
        let m = Pixel::new(503.0, 395.0);
        c.bench_function(&format!("control_step_{}", law.key()), |b| {
            b.iter(|| {
                let mut fresh = servo.clone();
                black_box(fresh.step(Some(m), &dq, &pos, &mut rng))
            })
        });
    }
}

criterion_group!(benches, pso, control_step);
criterion_main!(benches);
