//! The link layer against the fake: character counting keeps GRBL's RX
//! buffer within 127 bytes, a banner clears the reply queue, any byte
//! stream is survived, and a reconnect is an explicit, working action.

#![cfg(unix)]

use std::time::Duration;

use crate::fake_grbl::{FakeGrbl, Knobs};
use ctrvs::config::{Config, MotorDriver};
use ctrvs::hw::grbl::link::{Link, LinkError, LinkOptions};
use ctrvs::hw::grbl::protocol::{RX_BUFFER_BYTES, realtime};
use ctrvs::hw::{GrblMotors, MotorError, Motors};
use proptest::prelude::*;
use serialport::SerialPort;

fn options() -> LinkOptions {
    LinkOptions {
        poll_period: Duration::from_millis(20),
        silence_timeout: Duration::from_millis(300),
        max_garbage_lines: 3,
        stop_confirm: Duration::from_millis(200),
    }
}

fn link(knobs: Knobs) -> (FakeGrbl, Link) {
    let (fake, slave) = FakeGrbl::start(knobs);
    let link = Link::start(
        Box::new(slave),
        "pty",
        options(),
        Duration::from_millis(100),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    // As the driver's handshake does: nothing is sent before the banner.
    assert!(link.wait_until(Duration::from_secs(2), |s| s.banner.is_some()));
    (fake, link)
}

#[test]
fn character_counting_fills_but_never_overflows_the_rx_buffer() {
    let knobs = Knobs {
        ok_delay: Duration::from_millis(3),
        ..Knobs::default()
    };
    let (fake, link) = link(knobs);
    let ids: Vec<u64> = (0..60)
        .map(|_| {
            link.send_line("G4 P0", Duration::from_secs(2))
                .unwrap_or_else(|e| panic!("{e}"))
        })
        .collect();
    for id in ids {
        link.wait_line(id, "G4 P0", Duration::from_secs(2))
            .unwrap_or_else(|e| panic!("{e}"));
    }
    let max = fake.seen().max_rx_bytes;
    assert!(max <= RX_BUFFER_BYTES, "{max} bytes in flight");
    // It streamed (more than one line in flight), not stop-and-wait.
    assert!(max > 60, "only {max} bytes ever in flight");
    assert_eq!(link.state().in_flight_bytes(), 0);
}

#[test]
fn lines_over_80_characters_are_refused_before_sending() {
    let (fake, link) = link(Knobs::default());
    let long = format!("G1 X{}", "1".repeat(80));
    assert!(link.send_line(&long, Duration::from_millis(100)).is_err());
    std::thread::sleep(Duration::from_millis(30));
    assert!(fake.seen().lines.is_empty());
}

#[test]
fn a_banner_fails_pending_lines_and_clears_the_count() {
    let knobs = Knobs {
        ok_delay: Duration::from_millis(500),
        ..Knobs::default()
    };
    let (fake, link) = link(knobs);
    let id = link
        .send_line("G4 P0", Duration::from_secs(1))
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(link.state().in_flight_bytes() > 0);
    link.send_realtime(&[realtime::SOFT_RESET])
        .unwrap_or_else(|e| panic!("{e}"));
    let r = link.wait_line(id, "G4 P0", Duration::from_secs(2));
    assert!(
        matches!(&r, Err(LinkError::ResetBeforeReply(l)) if l == "G4 P0"),
        "{r:?}"
    );
    let err = r.err().map(|e| e.to_string()).unwrap_or_default();
    assert!(err.contains("controller reset before replying"), "{err}");
    assert_eq!(link.state().in_flight_bytes(), 0);
    fake.knobs().ok_delay = Duration::ZERO;
    assert!(link.command("G4 P0", Duration::from_secs(1)).is_ok());
}

fn grbl_config(port: &str) -> Config {
    let mut c = Config::default();
    c.motors.driver = MotorDriver::Grbl;
    c.motors.port = port.into();
    c.motors.grbl.poll_hz = 50.0;
    c.motors.grbl.banner_timeout_ms = 200;
    c.motors.grbl.reply_timeout_ms = 1000;
    c.safety.link_timeout_ms = 500;
    c
}

#[test]
fn reconnect_after_a_fault_is_explicit_and_works() {
    let (master, slave) = serialport::TTYPort::pair().unwrap_or_else(|e| panic!("{e}"));
    let port = slave.name().unwrap_or_default();
    drop(slave);
    let fake = FakeGrbl::on(master, Knobs::default(), false);
    let mut m = GrblMotors::open(&grbl_config(&port)).unwrap_or_else(|e| panic!("{e}"));
    assert!(m.poll().is_ok());
    let stopper = m.stopper().unwrap_or_else(|| panic!("no stopper"));
    fake.knobs().silent = true;
    let mut faulted = false;
    for _ in 0..200 {
        if matches!(m.poll(), Err(MotorError::Link(_))) {
            faulted = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(faulted, "silence never faulted");
    fake.knobs().silent = false;
    // Still latched until the operator reconnects.
    assert!(m.poll().is_err());
    m.reconnect().unwrap_or_else(|e| panic!("{e}"));
    assert!(m.poll().is_ok());
    // A stopper handed out before the reconnect drives the new link.
    let before = fake.seen().realtime.len();
    stopper().unwrap_or_else(|e| panic!("{e}"));
    let mut arrived = false;
    for _ in 0..200 {
        if fake.seen().realtime.len() > before {
            arrived = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(arrived, "the old stopper did not reach the new link");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    #[test]
    fn any_byte_stream_from_the_controller_is_survived(
        bytes in proptest::collection::vec(any::<u8>(), 0..600)
    ) {
        let mut c = grbl_config("pty");
        c.motors.grbl.banner_timeout_ms = 500;
        let (fake, slave) = FakeGrbl::start(Knobs::default());
        let mut m = GrblMotors::from_port(Box::new(slave), "pty", &c)
            .unwrap_or_else(|e| panic!("{e}"));
        fake.knobs().inject = bytes;
        std::thread::sleep(Duration::from_millis(30));
        // Either still fine or a readable link fault; never a panic or hang.
        for _ in 0..3 {
            match m.poll() {
                Ok(_) | Err(MotorError::Link(_)) => {}
                Err(e) => prop_assert!(false, "unexpected {e:?}"),
            }
        }
        let _ = m.start_move(&ctrvs::units::JointVector::new(0.01, 0.0, 0.0));
        prop_assert!(m.stop().is_ok());
    }
}

#[test]
fn push_messages_between_a_line_and_its_ok_are_not_replies() {
    let knobs = Knobs {
        // Long enough that both lines are still waiting for their `ok` while
        // the pushes arrive, even with both cores loaded.
        ok_delay: Duration::from_millis(1000),
        ..Knobs::default()
    };
    let (fake, link) = link(knobs);
    let first = link
        .send_line("G4 P0", Duration::from_secs(1))
        .unwrap_or_else(|e| panic!("{e}"));
    let second = link
        .send_line("$I", Duration::from_secs(1))
        .unwrap_or_else(|e| panic!("{e}"));
    // Status reports, a message and an alarm arrive before either `ok`.
    // The fake answers with Idle, which clears an alarm: inject the alarm
    // only once all three reports are in. Generous waits: the other tests
    // in this binary load both cores.
    for _ in 0..3 {
        link.send_realtime(&[realtime::STATUS])
            .unwrap_or_else(|e| panic!("{e}"));
    }
    assert!(link.wait_until(Duration::from_secs(10), |s| {
        s.status.as_ref().is_some_and(|st| st.seq >= 3)
    }));
    fake.knobs().inject = b"[MSG:Pgm End]\r\nALARM:2\r\n".to_vec();
    assert!(link.wait_until(Duration::from_secs(10), |s| s.alarm.is_some()));
    {
        let s = link.state();
        assert_eq!(s.in_flight_bytes(), "G4 P0\n".len() + "$I\n".len());
    }
    let r1 = link.wait_line(first, "G4 P0", Duration::from_secs(5));
    assert!(r1.is_ok(), "{r1:?}");
    let r2 = link
        .wait_line(second, "$I", Duration::from_secs(5))
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(r2.iter().any(|l| l.starts_with("[VER:")), "{r2:?}");
    assert_eq!(link.state().in_flight_bytes(), 0);
    let alarm = link.state().alarm.clone().unwrap_or_default();
    assert!(
        alarm.contains("ALARM:2 (motion target exceeds machine travel"),
        "{alarm}"
    );
}
