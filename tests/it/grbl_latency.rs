//! Measured, not asserted: STOP-to-first-byte latency and status freshness
//! against the fake controller on a pty. Run with `-- --nocapture` to see
//! the figures (targets: STOP p99 <= 5 ms; fresh position <= 2 poll
//! periods). The only assertions are functional: every STOP byte arrived.

#![cfg(unix)]

use std::time::{Duration, Instant};

use crate::fake_grbl::{FakeGrbl, Knobs};
use ctrvs::config::{Config, MotorDriver};
use ctrvs::hw::{GrblMotors, Motors};

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted.get(i).copied().unwrap_or(f64::NAN)
}

fn report(name: &str, unit: &str, mut v: Vec<f64>) {
    v.sort_by(f64::total_cmp);
    eprintln!(
        "{name}: n={} p50={:.3}{unit} p99={:.3}{unit} max={:.3}{unit}",
        v.len(),
        percentile(&v, 0.5),
        percentile(&v, 0.99),
        v.last().copied().unwrap_or(f64::NAN)
    );
}

fn config() -> Config {
    let mut c = Config::default();
    c.motors.driver = MotorDriver::Grbl;
    c.motors.grbl.poll_hz = 20.0;
    c.motors.grbl.banner_timeout_ms = 1000;
    c
}

#[test]
fn stop_to_first_byte_and_status_freshness_figures() {
    let c = config();
    let (fake, slave) = FakeGrbl::start(Knobs::default());
    let mut m = GrblMotors::from_port(Box::new(slave), "pty", &c).unwrap_or_else(|e| panic!("{e}"));

    // STOP call -> 0x85 received by the peer (stricter than "on the wire").
    let n = 200;
    let mut to_wire = Vec::new();
    let mut to_peer = Vec::new();
    for _ in 0..n {
        let before = fake.realtime_len();
        let t0 = Instant::now();
        m.stop().unwrap_or_else(|e| panic!("{e}"));
        if let Some(w) = m.last_stop_byte_at() {
            to_wire.push((w - t0).as_secs_f64() * 1e3);
        }
        let end = Instant::now() + Duration::from_secs(1);
        loop {
            if let Some((b, at)) = fake.realtime_at(before) {
                assert_eq!(b, 0x85);
                to_peer.push((at.saturating_duration_since(t0)).as_secs_f64() * 1e3);
                break;
            }
            assert!(Instant::now() < end, "a STOP byte never reached the peer");
            std::thread::sleep(Duration::from_micros(200));
        }
    }
    assert_eq!(to_peer.len(), n);
    report("STOP call -> byte written", "ms", to_wire);
    report("STOP call -> byte read by peer", "ms", to_peer);

    // Age of the position poll() returns, in poll periods, sampled at
    // arbitrary moments while the background poller runs.
    let period = 1.0 / c.motors.grbl.poll_hz;
    let mut ages = Vec::new();
    for i in 0..60 {
        assert!(m.poll().is_ok());
        if let Some(a) = m.status_age() {
            ages.push(a.as_secs_f64() / period);
        }
        std::thread::sleep(Duration::from_millis(7 + (i * 13) % 31));
    }
    report("status age at poll()", " periods", ages);
}

#[test]
fn ctrvs_stop_process_spawn_to_first_byte_figures() {
    use serialport::SerialPort;
    let (master, slave) = serialport::TTYPort::pair().unwrap_or_else(|e| panic!("{e}"));
    let port = slave.name().unwrap_or_default();
    drop(slave);
    let fake = FakeGrbl::on(master, Knobs::default(), false);
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let config = dir.path().join("bench.toml");
    let toml = format!(
        "[motors]\ndriver = \"grbl\"\nport = \"{port}\"\n\n[motors.grbl]\nbanner_timeout_ms = 100\n"
    );
    std::fs::write(&config, toml).unwrap_or_else(|e| panic!("{e}"));
    let mut figures = Vec::new();
    for _ in 0..15 {
        let before = fake.realtime_len();
        let t0 = Instant::now();
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_ctrvs-stop"))
            .arg("--config")
            .arg(&config)
            .output()
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (b, at) = fake
            .realtime_at(before)
            .unwrap_or_else(|| panic!("ctrvs-stop sent no real-time byte"));
        assert_eq!(b, 0x85);
        figures.push(at.saturating_duration_since(t0).as_secs_f64() * 1e3);
    }
    report("`ctrvs-stop` spawn -> byte read by peer", "ms", figures);
}

#[test]
fn silence_to_fault_figure() {
    let mut c = config();
    c.safety.link_timeout_ms = 300;
    let (fake, slave) = FakeGrbl::start(Knobs::default());
    let mut m = GrblMotors::from_port(Box::new(slave), "pty", &c).unwrap_or_else(|e| panic!("{e}"));
    assert!(m.poll().is_ok());
    fake.knobs().silent = true;
    let t0 = Instant::now();
    let end = t0 + Duration::from_secs(5);
    let reason = loop {
        match m.poll() {
            Err(e) => break e.to_string(),
            Ok(_) => {
                assert!(Instant::now() < end, "silence never tripped a fault");
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    };
    eprintln!(
        "silence -> latched fault: {:.0} ms (link_timeout_ms = {}): {reason}",
        t0.elapsed().as_secs_f64() * 1e3,
        c.safety.link_timeout_ms
    );
}
