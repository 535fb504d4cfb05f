//! STOP-to-first-byte latency against the fake GRBL peer on a pty: from the
//! `Stopper` call to the jog-cancel byte being read by the peer (stricter
//! than "on the wire"), and the cost of a cached `poll()`.
//! Target: STOP p99 <= 5 ms. Run by the lead: `cargo bench --bench grbl`.

/// The integration tests' fake controller; the bench drives only part of it.
#[path = "../tests/it/fake_grbl.rs"]
#[allow(dead_code)]
mod fake_grbl;

use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use ctrvs::config::{Config, MotorDriver};
use ctrvs::hw::{GrblMotors, Motors};
use fake_grbl::{FakeGrbl, Knobs};

fn connect() -> (FakeGrbl, GrblMotors) {
    let mut c = Config::default();
    c.motors.driver = MotorDriver::Grbl;
    c.motors.grbl.poll_hz = 20.0;
    c.safety.link_timeout_ms = 2000;
    let (fake, slave) = FakeGrbl::start(Knobs::default());
    let m = GrblMotors::from_port(Box::new(slave), "pty", &c)
        .unwrap_or_else(|e| panic!("connect to the fake: {e}"));
    (fake, m)
}

fn stop_latency(c: &mut Criterion) {
    let (fake, mut m) = connect();
    let stopper = m.stopper().unwrap_or_else(|| panic!("grbl has a stopper"));
    c.bench_function("grbl stop -> byte read by peer", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let before = fake.realtime_len();
                let t0 = Instant::now();
                stopper().unwrap_or_else(|e| panic!("{e}"));
                let end = t0 + Duration::from_secs(1);
                let at = loop {
                    if let Some((_, at)) = fake.realtime_at(before) {
                        break at;
                    }
                    if Instant::now() > end {
                        panic!("STOP byte never reached the peer");
                    }
                    std::hint::spin_loop();
                };
                total += at.saturating_duration_since(t0);
            }
            total
        })
    });
    c.bench_function("grbl poll (cached status)", |b| {
        b.iter(|| m.poll().unwrap_or_else(|e| panic!("{e}")))
    });
}

criterion_group!(benches, stop_latency);
criterion_main!(benches);
