//! The GRBL driver against the fake controller on a pty pair. No timing
//! assertions: waits are bounded, and what is asserted is behaviour.

#![cfg(unix)]

use std::time::{Duration, Instant};

use crate::fake_grbl::{FakeGrbl, Knobs};
use ctrvs::config::{Config, MotorDriver};
use ctrvs::hw::{
    AtJointLimit, GrblMotors, LimitedMotors, MotorError, MotorState, Motors, move_and_wait,
};
use ctrvs::units::JointVector;

fn config() -> Config {
    let mut c = Config::default();
    c.motors.driver = MotorDriver::Grbl;
    c.motors.port = "/dev/null".into();
    c.motors.grbl.max_rate_per_min = [6000.0, 6000.0, 600.0];
    c.motors.grbl.poll_hz = 50.0;
    c.motors.grbl.banner_timeout_ms = 1000;
    // Generous bounds: two shared cores must not trip a watchdog by accident.
    c.motors.grbl.reply_timeout_ms = 1000;
    c.motors.grbl.stop_confirm_ms = 500;
    c.safety.link_timeout_ms = 1000;
    c
}

fn connect(knobs: Knobs, c: &Config) -> (FakeGrbl, GrblMotors) {
    let (fake, slave) = FakeGrbl::start(knobs);
    let motors = GrblMotors::from_port(Box::new(slave), "pty", c).unwrap_or_else(|e| panic!("{e}"));
    (fake, motors)
}

/// Polls until `pred` or a generous bound; returns the last status.
fn poll_until(
    m: &mut dyn Motors,
    bound: Duration,
    pred: impl Fn(&ctrvs::hw::MotorStatus) -> bool,
) -> ctrvs::hw::MotorStatus {
    let end = Instant::now() + bound;
    loop {
        let s = m.poll().unwrap_or_else(|e| panic!("{e}"));
        if pred(&s) || Instant::now() > end {
            return s;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn handshake_reads_build_info_and_warns_on_steps_mismatch() {
    let knobs = Knobs {
        steps: [80.0, 400.0, 509.3],
        ..Knobs::default()
    };
    let (_fake, m) = connect(knobs, &config());
    let notes = m.notes().join("\n");
    assert!(notes.contains("Grbl 1.1h"), "{notes}");
    assert!(notes.contains("[VER:1.1h"), "{notes}");
    assert!(notes.contains("$100=80"), "{notes}");
    assert!(!notes.contains("$101="), "{notes}");
}

#[test]
fn jog_completes_and_position_matches() {
    let c = config();
    let (fake, m) = connect(Knobs::default(), &c);
    let mut m = LimitedMotors::new(m, c.motors.step_limits(), AtJointLimit::Clamp);
    let dq = JointVector::new(1.5, -0.75, 0.1);
    let (commanded, status) = move_and_wait(
        &mut m,
        &dq,
        Duration::from_millis(10),
        Duration::from_secs(5),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(status.state, MotorState::Idle);
    let at = status
        .position_rad
        .unwrap_or_else(|| panic!("position unknown"));
    assert!((commanded - dq).norm() < 1e-3, "{commanded} vs {dq}");
    // The fake reports MPos with 3 decimals: 1 um -> ~8e-4 motor rad on q1/q2.
    assert!((at - dq).norm() < 2e-3, "{at} vs {dq}");
    let jogs = fake.jog_lines();
    assert_eq!(jogs.len(), 1, "{jogs:?}");
    assert!(jogs[0].starts_with("$J=G91 G21 X"), "{jogs:?}");
}

#[test]
fn wpos_reports_with_occasional_wco_give_machine_position() {
    let knobs = Knobs {
        wpos_mode: true,
        wco: [10.0, -5.0, 0.5],
        ..Knobs::default()
    };
    let c = config();
    let (_fake, mut m) = connect(knobs, &c);
    let dq = JointVector::new(0.5, 0.5, 0.05);
    let (_, status) = move_and_wait(
        &mut m,
        &dq,
        Duration::from_millis(10),
        Duration::from_secs(5),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let at = status
        .position_rad
        .unwrap_or_else(|| panic!("position unknown"));
    assert!((at - dq).norm() < 2e-3, "{at} vs {dq}");
}

#[test]
fn stop_during_a_jog_ends_motion_without_losing_position() {
    let mut c = config();
    c.motors.step_duration_s = 3.0; // a slow jog, so STOP lands mid-move
    let (fake, mut m) = connect(Knobs::default(), &c);
    let dq = JointVector::new(2.0, 0.0, 0.0);
    m.start_move(&dq).unwrap_or_else(|e| panic!("{e}"));
    let moving = poll_until(&mut m, Duration::from_secs(2), |s| {
        s.state == MotorState::Moving
    });
    assert_eq!(moving.state, MotorState::Moving);
    // Let it travel a measurable distance (the fake reports 1 um steps).
    std::thread::sleep(Duration::from_millis(300));
    m.stop().unwrap_or_else(|e| panic!("{e}"));
    m.wait_stop_confirmed(Duration::from_secs(2))
        .unwrap_or_else(|e| panic!("{e}"));
    let s = m.poll().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.state, MotorState::Idle);
    let at = s
        .position_rad
        .unwrap_or_else(|| panic!("position lost by a jog cancel"));
    assert!(at[0] > 0.0 && at[0] < dq[0] - 0.1, "stopped at {at}");
    let seen = fake.seen();
    assert_eq!(seen.realtime.first().map(|r| r.0), Some(0x85));
    assert_eq!(seen.resets_in_motion, 0);
    // Still stopped a while later (the jog was flushed, not paused).
    std::thread::sleep(Duration::from_millis(100));
    let later = m.poll().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(later.position_rad, Some(at));
}

#[test]
fn ignored_stop_escalates_to_reset_alarm_3_and_unknown_position() {
    let mut c = config();
    c.motors.step_duration_s = 3.0;
    let knobs = Knobs {
        ignore_stop: true,
        ..Knobs::default()
    };
    let (fake, m) = connect(knobs, &c);
    let mut m = LimitedMotors::new(m, c.motors.step_limits(), AtJointLimit::Clamp);
    m.start_move(&JointVector::new(2.0, 0.0, 0.0))
        .unwrap_or_else(|e| panic!("{e}"));
    // A runtime may repeat STOP every tick; that must not postpone the reset.
    let until = Instant::now() + Duration::from_millis(c.motors.grbl.stop_confirm_ms * 4);
    while Instant::now() < until && m.driver_mut().stop_confirmed_at().is_none() {
        m.stop().unwrap_or_else(|e| panic!("{e}"));
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        m.driver_mut().stop_confirmed_at().is_some(),
        "repeated STOPs postponed the escalation"
    );
    m.driver_mut()
        .wait_stop_confirmed(Duration::from_secs(3))
        .unwrap_or_else(|e| panic!("{e}"));
    let s = poll_until(&mut m, Duration::from_secs(2), |s| {
        matches!(s.state, MotorState::Alarm(_))
    });
    let MotorState::Alarm(why) = &s.state else {
        panic!("expected an alarm, got {s:?}")
    };
    assert!(
        why.contains("ALARM:3") && why.contains("reset while in motion"),
        "{why}"
    );
    assert_eq!(s.position_rad, None);
    assert_eq!(fake.seen().resets_in_motion, 1);
    let refused = m.start_move(&JointVector::new(0.1, 0.0, 0.0));
    assert!(
        matches!(refused, Err(MotorError::PositionUnknown(_))),
        "{refused:?}"
    );
    // The operator's explicit unlock clears the alarm and trusts the position.
    m.unlock().unwrap_or_else(|e| panic!("{e}"));
    let s = poll_until(&mut m, Duration::from_secs(2), |s| {
        s.state == MotorState::Idle
    });
    assert_eq!(s.state, MotorState::Idle);
    assert!(s.position_rad.is_some());
}

#[test]
fn error_n_is_refused_with_its_meaning_and_the_link_stays_up() {
    let knobs = Knobs {
        error_on_jog: Some(15),
        ..Knobs::default()
    };
    let (_fake, mut m) = connect(knobs, &config());
    let e = m.start_move(&JointVector::new(0.5, 0.0, 0.0));
    let Err(MotorError::Refused(text)) = &e else {
        panic!("expected Refused, got {e:?}")
    };
    assert!(
        text.contains("error:15 (jog target exceeds machine travel"),
        "{text}"
    );
    assert!(m.poll().is_ok());
}

#[test]
fn alarm_push_is_surfaced_with_its_meaning() {
    let (fake, mut m) = connect(Knobs::default(), &config());
    fake.knobs().inject = b"ALARM:1\r\n".to_vec();
    // The fake does not enter Alarm state by itself; the push is what counts.
    let end = Instant::now() + Duration::from_secs(2);
    let mut result;
    loop {
        result = m.start_move(&JointVector::new(0.1, 0.0, 0.0));
        if result.is_err() || Instant::now() > end {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let Err(MotorError::PositionUnknown(text)) = &result else {
        panic!("expected PositionUnknown after ALARM:1, got {result:?}")
    };
    assert!(text.contains("ALARM:1 (hard limit"), "{text}");
    let s = m.poll().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.position_rad, None);
}

#[test]
fn a_silent_controller_trips_a_link_fault() {
    let c = config();
    let (fake, mut m) = connect(Knobs::default(), &c);
    assert!(m.poll().is_ok());
    fake.knobs().silent = true;
    let end = Instant::now() + Duration::from_millis(c.safety.link_timeout_ms * 10);
    let err = loop {
        match m.poll() {
            Err(e) => break e,
            Ok(_) if Instant::now() > end => panic!("silence never tripped a fault"),
            Ok(_) => std::thread::sleep(Duration::from_millis(10)),
        }
    };
    let MotorError::Link(text) = &err else {
        panic!("expected a link fault, got {err:?}")
    };
    assert!(
        text.contains("silent") || text.contains("no status"),
        "{text}"
    );
    // Latched: moves are refused, STOP still writes its byte.
    assert!(matches!(
        m.start_move(&JointVector::new(0.1, 0.0, 0.0)),
        Err(MotorError::Link(_))
    ));
    assert!(m.stop().is_ok());
    // And it stays latched even if the controller speaks again.
    fake.knobs().silent = false;
    std::thread::sleep(Duration::from_millis(50));
    assert!(m.poll().is_err());
}

#[test]
fn a_lost_reply_latches_a_link_fault() {
    let knobs = Knobs::default();
    let (fake, mut m) = connect(knobs, &config());
    fake.knobs().drop_oks = 1;
    let e = m.start_move(&JointVector::new(0.2, 0.0, 0.0));
    let Err(MotorError::Link(text)) = &e else {
        panic!("expected a link fault, got {e:?}")
    };
    assert!(text.contains("no reply to `$J="), "{text}");
    assert!(matches!(m.poll(), Err(MotorError::Link(_))));
}

#[test]
fn one_garbage_line_is_tolerated_a_burst_latches_a_fault() {
    let (fake, mut m) = connect(Knobs::default(), &config());
    fake.knobs().inject = b"\xfe\x80\x13~~\r\n".to_vec();
    std::thread::sleep(Duration::from_millis(50));
    assert!(m.poll().is_ok());
    fake.knobs().inject = b"\xfe\xff\r\n\x80\x81\r\n\xc3\x28\r\n\xa0\xa1\r\n".to_vec();
    let end = Instant::now() + Duration::from_secs(2);
    let err = loop {
        match m.poll() {
            Err(e) => break e,
            Ok(_) if Instant::now() > end => panic!("garbage never tripped a fault"),
            Ok(_) => std::thread::sleep(Duration::from_millis(10)),
        }
    };
    assert!(err.to_string().contains("unparseable"), "{err}");
}

#[test]
fn unplugging_the_device_is_a_link_fault_not_a_panic() {
    let (fake, mut m) = connect(Knobs::default(), &config());
    assert!(m.poll().is_ok());
    drop(fake); // closes the master side: the "cable" is gone
    let end = Instant::now() + Duration::from_secs(3);
    let err = loop {
        match m.poll() {
            Err(e) => break e,
            Ok(_) if Instant::now() > end => panic!("unplug never tripped a fault"),
            Ok(_) => std::thread::sleep(Duration::from_millis(10)),
        }
    };
    assert!(matches!(err, MotorError::Link(_)), "{err:?}");
    let _ = m.stop(); // must not panic, whatever it returns
}

#[test]
fn no_banner_and_no_answer_is_a_readable_connect_error() {
    let knobs = Knobs {
        silent: true,
        ..Knobs::default()
    };
    let mut c = config();
    c.motors.grbl.banner_timeout_ms = 200;
    let (master, slave) = serialport::TTYPort::pair().unwrap_or_else(|e| panic!("{e}"));
    let _fake = FakeGrbl::on(master, knobs, false);
    let e = GrblMotors::from_port(Box::new(slave), "pty", &c).err();
    let text = e.map(|e| e.to_string()).unwrap_or_default();
    assert!(text.contains("no GRBL banner or status from pty"), "{text}");
}

#[test]
fn homing_re_references_an_unknown_position_and_is_refused_when_disabled() {
    let (fake, mut m) = connect(Knobs::default(), &config());
    let e = m.home(Duration::from_secs(2));
    assert!(
        e.as_ref().is_err_and(|e| e
            .to_string()
            .contains("error:5 (homing cycle is not enabled")),
        "{e:?}"
    );
    fake.knobs().homing = true;
    fake.knobs().inject = b"ALARM:1\r\n".to_vec();
    let s = poll_until(&mut m, Duration::from_secs(2), |s| s.position_rad.is_none());
    assert_eq!(s.position_rad, None);
    m.home(Duration::from_secs(2))
        .unwrap_or_else(|e| panic!("{e}"));
    let s = m.poll().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.position_rad, Some(JointVector::zeros()));
}

#[test]
fn the_stopper_ends_a_move_from_another_thread_while_the_owner_waits() {
    let mut c = config();
    c.motors.step_duration_s = 3.0;
    let (fake, m) = connect(Knobs::default(), &c);
    let mut m = LimitedMotors::new(m, c.motors.step_limits(), AtJointLimit::Clamp);
    let stopper = m.stopper().unwrap_or_else(|| panic!("grbl has a stopper"));
    let owner = std::thread::spawn(move || {
        let r = move_and_wait(
            &mut m,
            &JointVector::new(2.0, 0.0, 0.0),
            Duration::from_millis(10),
            Duration::from_secs(10),
        );
        (r, m)
    });
    // Wait until the jog is under way, then stop it from this thread.
    let end = Instant::now() + Duration::from_secs(3);
    while fake.jog_lines().is_empty() && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(200));
    stopper().unwrap_or_else(|e| panic!("{e}"));
    let (r, _m) = owner.join().unwrap_or_else(|_| panic!("owner panicked"));
    let (_, status) = r.unwrap_or_else(|e| panic!("{e}"));
    let at = status
        .position_rad
        .unwrap_or_else(|| panic!("position lost"));
    assert!(at[0] < 2.0 - 0.1, "the move ran to the end: {at}");
    assert_eq!(fake.seen().realtime.first().map(|r| r.0), Some(0x85));
}

#[test]
fn an_unexpected_restart_marks_the_position_unknown() {
    let (fake, mut m) = connect(Knobs::default(), &config());
    assert!(
        m.poll()
            .unwrap_or_else(|e| panic!("{e}"))
            .position_rad
            .is_some()
    );
    // A banner we did not cause (power glitch, hardware reset).
    fake.knobs().inject = format!("\r\n{}\r\n", crate::fake_grbl::BANNER).into_bytes();
    let s = poll_until(&mut m, Duration::from_secs(2), |s| s.position_rad.is_none());
    assert_eq!(s.position_rad, None);
    let e = m.start_move(&JointVector::new(0.1, 0.0, 0.0));
    assert!(
        matches!(&e, Err(MotorError::PositionUnknown(t)) if t.contains("restarted unexpectedly")),
        "{e:?}"
    );
}

#[test]
fn our_own_soft_reset_out_of_hold_keeps_the_position() {
    let (fake, mut m) = connect(Knobs::default(), &config());
    let dq = JointVector::new(0.5, 0.0, 0.0);
    move_and_wait(
        &mut m,
        &dq,
        Duration::from_millis(10),
        Duration::from_secs(5),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    // Someone pressed feed hold on the board: Hold:0, not a jog. The stop
    // path for a non-jog state is feed hold, then a reset once Hold:0.
    fake_hold(&fake);
    let s = poll_until(&mut m, Duration::from_secs(2), |s| {
        s.state == MotorState::Hold
    });
    assert_eq!(s.state, MotorState::Hold);
    m.stop().unwrap_or_else(|e| panic!("{e}"));
    m.wait_stop_confirmed(Duration::from_secs(3))
        .unwrap_or_else(|e| panic!("{e}"));
    let s = poll_until(&mut m, Duration::from_secs(2), |s| {
        s.state == MotorState::Idle
    });
    assert_eq!(s.state, MotorState::Idle);
    let at = s
        .position_rad
        .unwrap_or_else(|| panic!("our own reset lost the position"));
    assert!((at - dq).norm() < 2e-3, "{at}");
    let rt: Vec<u8> = fake.seen().realtime.iter().map(|r| r.0).collect();
    assert!(
        rt.ends_with(&[b'!', 0x18]) || rt.ends_with(&[0x85, 0x18]),
        "{rt:?}"
    );
}

/// Puts the fake into Hold:0 the way the board's hold button would.
fn fake_hold(fake: &FakeGrbl) {
    fake.knobs().hold_now = true;
}

#[test]
fn jog_feed_follows_the_step_duration_capped_by_the_lower_max_rate() {
    let c = config(); // X cap 6000 mm/min in config
    let knobs = Knobs {
        rates: [30.0, 6000.0, 600.0], // the controller's $110 is lower
        ..Knobs::default()
    };
    let (fake, mut m) = connect(knobs, &c);
    assert!(m.notes().join("\n").contains("$110=30"), "{:?}", m.notes());
    // q2 alone: 1 rad = 1.273 mm in 0.1 s = 763.9 mm/min, under the cap.
    m.start_move(&JointVector::new(0.0, 1.0, 0.0))
        .unwrap_or_else(|e| panic!("{e}"));
    // q1 alone: would be 763.9 mm/min, capped by $110 to 30.
    std::thread::sleep(Duration::from_millis(200));
    let _ = poll_until(&mut m, Duration::from_secs(3), |s| {
        s.state == MotorState::Idle
    });
    m.start_move(&JointVector::new(1.0, 0.0, 0.0))
        .unwrap_or_else(|e| panic!("{e}"));
    let jogs = fake.jog_lines();
    assert_eq!(jogs.len(), 2, "{jogs:?}");
    assert!(jogs[0].ends_with(" F763.9"), "{jogs:?}");
    assert!(jogs[1].ends_with(" F30.0"), "{jogs:?}");
}

/// Issue #9 row 7: `$110=0`, `$111=-5`, `$112=nan` (and the same for steps
/// per unit and acceleration) make every jog a silent no-op; the driver
/// refuses them at connect, naming the setting.
#[test]
fn settings_that_forbid_motion_are_refused_at_connect() {
    for raw in ["$110=0", "$111=-5", "$112=nan", "$100=0", "$121=-1"] {
        let knobs = Knobs {
            raw_settings: vec![raw.to_string()],
            ..Knobs::default()
        };
        let (_fake, slave) = FakeGrbl::start(knobs);
        let shown = match GrblMotors::from_port(Box::new(slave), "pty", &config()) {
            Ok(_) => panic!("{raw}: connected, but no motion is possible"),
            Err(e) => e.to_string(),
        };
        let setting = raw.split('=').next().unwrap_or(raw);
        assert!(shown.contains(&format!("{setting}=")), "{raw}: {shown}");
        assert!(shown.contains("no motion is possible"), "{raw}: {shown}");
        assert!(!shown.contains('\n'), "{raw}: {shown}");
    }
}
