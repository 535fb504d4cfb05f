//! Opt-in: the driver against a real GRBL 1.1 controller (or grbl-sim on a
//! pty, see docs/grbl.md). Ignored by default so it never counts as a pass;
//! run with
//!
//!   CTRVS_GRBL_PORT=/dev/ttyUSB0 [CTRVS_GRBL_CONFIG=config/grbl-bench.toml] \
//!     cargo test --test grbl_real -- --ignored --nocapture
//!
//! It moves q1 by +0.5 mm and back, and stops a 5 mm jog midway: clear the
//! workspace first. Without CTRVS_GRBL_PORT it prints why and returns.

use std::path::Path;
use std::time::{Duration, Instant};

use ctrvs::config::{MotorDriver, load_config};
use ctrvs::hw::{GrblMotors, LimitedMotors, MotorState, Motors, StepLimits, move_and_wait};
use ctrvs::units::JointVector;

#[test]
#[ignore = "needs a real GRBL 1.1 controller: set CTRVS_GRBL_PORT and run with --ignored"]
fn real_controller_jog_and_stop() {
    let Ok(port) = std::env::var("CTRVS_GRBL_PORT") else {
        eprintln!(
            "SKIPPED grbl_real: CTRVS_GRBL_PORT is not set (e.g. /dev/ttyUSB0); nothing was tested"
        );
        return;
    };
    let path =
        std::env::var("CTRVS_GRBL_CONFIG").unwrap_or_else(|_| "config/grbl-bench.toml".into());
    let mut c = load_config(Path::new(&path)).unwrap_or_else(|e| panic!("{e}"));
    c.motors.driver = MotorDriver::Grbl;
    c.motors.port = port;
    // Through the same limits decorator as the console: nothing leaves the
    // host outside the configured joint limits and max step.
    let grbl = GrblMotors::open(&c).unwrap_or_else(|e| panic!("connect: {e}"));
    let mut m = LimitedMotors::new(grbl, StepLimits::from_config(&c.motors));
    for n in m.notes() {
        eprintln!("note: {n}");
    }
    let s = m.poll().unwrap_or_else(|e| panic!("{e}"));
    eprintln!("status: {s:?} raw {:?}", m.raw_status());
    if s.state != MotorState::Idle || s.position_rad.is_none() {
        panic!("controller not idle with a known position ({s:?}); home or unlock first");
    }
    let map = c.joint_map();
    let poll = Duration::from_secs_f64(1.0 / c.motors.grbl.poll_hz);
    let timeout = Duration::from_secs(10);
    let start = s.position_rad.unwrap_or_default();

    // +0.5 mm on q1, then back: the position must follow.
    let dq = map.motor_delta(&JointVector::new(0.5, 0.0, 0.0));
    let (_, there) = move_and_wait(&mut m, &dq, poll, timeout).unwrap_or_else(|e| panic!("{e}"));
    let moved = map.joint_delta(&(there.position_rad.unwrap_or_default() - start));
    eprintln!("moved {moved:?} mm");
    assert!((moved[0] - 0.5).abs() < 0.01, "q1 moved {} mm", moved[0]);
    move_and_wait(&mut m, &-dq, poll, timeout).unwrap_or_else(|e| panic!("{e}"));

    // A 5 mm request (clamped to one max step, 2.55 mm on the bench) takes
    // longer than 100 ms: stop it midway.
    let long = map.motor_delta(&JointVector::new(5.0, 0.0, 0.0));
    m.start_move(&long).unwrap_or_else(|e| panic!("{e}"));
    std::thread::sleep(Duration::from_millis(100));
    let t0 = Instant::now();
    m.stop().unwrap_or_else(|e| panic!("{e}"));
    let g = m.inner_mut();
    g.wait_stop_confirmed(Duration::from_secs(3))
        .unwrap_or_else(|e| panic!("{e}"));
    eprintln!(
        "STOP call -> byte written {:?}; -> motion ended {:?}",
        g.last_stop_byte_at()
            .map(|t| t.saturating_duration_since(t0)),
        g.stop_confirmed_at()
            .map(|t| t.saturating_duration_since(t0))
    );
    let s = m.poll().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.state, MotorState::Idle);
    assert!(
        s.position_rad.is_some(),
        "a jog cancel must keep the position"
    );
    let back = s.position_rad.unwrap_or_default() - start;
    move_and_wait(&mut m, &-back, poll, timeout).unwrap_or_else(|e| panic!("{e}"));
}
