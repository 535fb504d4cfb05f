//! `ctrvs hw ...`: bench bring-up of the motor controller without the
//! console. Every subcommand goes through the same factory and safety
//! decorator as the console, so what works here works there.

use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use serde_json::json;

use super::EXIT_BAD_INPUT;
use crate::config::Config;
use crate::hw::{Homing, MotorState, MotorStatus, Motors, open_and_stop, open_motors};
use crate::units::{JOINT_NAMES, JointVector};

/// What `ctrvs hw` was asked to do.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum HwAction {
    /// List the serial ports this machine has.
    Ports,
    /// Connect, print state and joint position (q1 mm, q2 mm, q3 deg).
    Status {
        /// One JSON object: `{"state":..,"q":[q1,q2,q3],"raw":"<...>"}`.
        #[arg(long)]
        json: bool,
    },
    /// Move one joint by DELTA joint units (mm for q1/q2, degrees for q3);
    /// refused if the target lies outside the configured limits.
    Jog {
        /// q1, q2 or q3.
        joint: String,
        /// Relative move, mm or degrees.
        #[arg(allow_negative_numbers = true, value_parser = finite_number)]
        delta: f64,
    },
    /// Stop any motion now (jog cancel / feed hold), confirm, print status.
    Stop,
    /// Clear a controller alarm (GRBL `$X`); the operator vouches for the position.
    Unlock,
    /// Run the controller's homing cycle (GRBL `$H`, needs `$22=1`).
    Home {
        /// Longest the cycle may take, seconds (1..3600).
        #[arg(long, default_value_t = 60.0, allow_negative_numbers = true, value_parser = homing_timeout_s)]
        timeout_s: f64,
    },
}

/// A finite number (clap value parser).
fn finite_number(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err("expected a finite number".into()),
    }
}

/// Longest homing cycle accepted, seconds: a homing cycle crawls the whole
/// travel of every axis, which takes minutes at most, never hours.
const HOMING_TIMEOUT_S: (f64, f64) = (1.0, 3600.0);

/// `--timeout-s` of `hw home` (clap value parser).
fn homing_timeout_s(text: &str) -> Result<f64, String> {
    let (lo, hi) = HOMING_TIMEOUT_S;
    match finite_number(text) {
        Ok(v) if (lo..=hi).contains(&v) => Ok(v),
        _ => Err(format!("expected seconds between {lo} and {hi}")),
    }
}

/// Seconds as a `Duration`, or a one-line error naming what they are for
/// (`Duration::from_secs_f64` panics on huge, negative or NaN values).
fn seconds(what: &str, s: f64) -> Result<Duration, (u8, String)> {
    Duration::try_from_secs_f64(s).map_err(|_| {
        (
            EXIT_BAD_INPUT,
            format!("{what} of {s:e} s is not a usable duration"),
        )
    })
}

/// Exit code for motor link, alarm or refusal.
const EXIT_MOTORS: u8 = 1;

/// The signals that end `hw jog` and `hw home` with a STOP, with their
/// exit codes (128 + the signal's number): Ctrl-C, a kill, and a terminal
/// or SSH session gone. Without a handler the process dies at once and the
/// controller finishes the move it was given (on grbl-sim a SIGHUP left
/// `hw jog q1 -10` jogging 1 mm more, to the end of its step).
#[cfg(unix)]
const STOP_SIGNALS: [(&str, u8); 3] = [("SIGINT", 130), ("SIGTERM", 143), ("SIGHUP", 129)];
#[cfg(not(unix))]
const STOP_SIGNALS: [(&str, u8); 1] = [("Ctrl-C", 130)];

/// Which of [`STOP_SIGNALS`] came (`usize::MAX` none), so a jog that ends
/// because of its STOP is not reported as a success.
static SIGNALLED: AtomicUsize = AtomicUsize::new(usize::MAX);

/// The exit code and message for a signal that came, if one did.
fn signalled() -> Option<(u8, String)> {
    let (name, code) = STOP_SIGNALS.get(SIGNALLED.load(Ordering::SeqCst))?;
    Some((*code, format!("{name}: stopped")))
}

pub fn run(config: &Config, action: &HwAction) -> ExitCode {
    let result = match action {
        HwAction::Ports => ports(),
        HwAction::Status { json } => status(config, *json),
        HwAction::Jog { joint, delta } => jog(config, joint, *delta),
        HwAction::Stop => stop(config),
        HwAction::Unlock => unlock(config),
        HwAction::Home { timeout_s } => home(config, *timeout_s),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err((code, message)) => {
            crate::stdio::errln!("ctrvs hw: {message}");
            ExitCode::from(code)
        }
    }
}

type Outcome = Result<(), (u8, String)>;

fn motors_err(e: impl std::fmt::Display) -> (u8, String) {
    (EXIT_MOTORS, format!("{e:#}"))
}

fn ports() -> Outcome {
    // serialport's sysfs scan panics when /sys/class/tty is missing
    // (containers); say so instead.
    if cfg!(target_os = "linux") && !std::path::Path::new("/sys/class/tty").is_dir() {
        crate::stdio::outln!("no serial ports: /sys/class/tty does not exist here");
        return Ok(());
    }
    let ports = serialport::available_ports().map_err(motors_err)?;
    if ports.is_empty() {
        crate::stdio::outln!(
            "no serial ports found (is the controller plugged in? see docs/grbl.md)"
        );
    }
    for p in ports {
        let kind = match p.port_type {
            serialport::SerialPortType::UsbPort(u) => format!(
                "usb {:04x}:{:04x} {}",
                u.vid,
                u.pid,
                u.product.unwrap_or_default()
            ),
            serialport::SerialPortType::PciPort => "pci".into(),
            serialport::SerialPortType::BluetoothPort => "bluetooth".into(),
            serialport::SerialPortType::Unknown => "unknown".into(),
        };
        crate::stdio::outln!("{}\t{kind}", p.port_name);
    }
    Ok(())
}

/// Joint values for display: q1, q2 mm; q3 degrees.
fn display_q(config: &Config, status: &MotorStatus) -> Option<[f64; 3]> {
    let q = config.joint_map().joint_from_motor(&status.position_rad?);
    Some([q[0], q[1], q[2].to_degrees()])
}

fn state_name(s: &MotorState) -> (&'static str, Option<&str>) {
    match s {
        MotorState::Idle => ("idle", None),
        MotorState::Moving => ("moving", None),
        MotorState::Hold => ("hold", None),
        MotorState::Alarm(a) => ("alarm", Some(a.as_str())),
    }
}

fn print_status(config: &Config, motors: &dyn Motors, status: &MotorStatus, as_json: bool) {
    let q = display_q(config, status);
    let (state, alarm) = state_name(&status.state);
    let raw = motors.raw_status().map(|r| format!("<{r}>"));
    if as_json {
        let v = json!({
            "driver": motors.describe(),
            "state": state,
            "alarm": alarm,
            "q": q,
            "raw": raw,
        });
        crate::stdio::outln!("{v}");
        return;
    }
    let position = match q {
        Some(q) => format!("q1 {:.3} mm  q2 {:.3} mm  q3 {:.2} deg", q[0], q[1], q[2]),
        None => "position UNKNOWN (re-home, or `ctrvs hw unlock` once verified)".into(),
    };
    crate::stdio::outln!("{}: {state}  {position}", motors.describe());
    if let Some(a) = alarm {
        crate::stdio::outln!("  alarm: {a}");
    }
    if let Some(r) = raw {
        crate::stdio::outln!("  raw: {r}");
    }
}

fn open(config: &Config) -> Result<Box<dyn Motors>, (u8, String)> {
    let m = open_motors(config, None).map_err(motors_err)?;
    for n in m.notes() {
        crate::stdio::errln!("  {n}");
    }
    Ok(m)
}

fn status(config: &Config, as_json: bool) -> Outcome {
    let mut m = open(config)?;
    let s = m.poll().map_err(motors_err)?;
    print_status(config, &*m, &s, as_json);
    Ok(())
}

fn jog(config: &Config, joint: &str, delta: f64) -> Outcome {
    let Some(index) = JOINT_NAMES.iter().position(|n| *n == joint) else {
        return Err((
            EXIT_BAD_INPUT,
            format!("unknown joint `{joint}`; expected q1, q2 or q3"),
        ));
    };
    let poll_every = seconds("the grbl poll period", 1.0 / config.motors.grbl.poll_hz)?;
    let timeout = seconds(
        "the step timeout",
        config.motors.step_duration_s * 20.0 + 2.0,
    )?;
    let mut m = open(config)?;
    stop_on_signals(&*m);
    let start = m.poll().map_err(motors_err)?;
    let Some(at) = start.position_rad else {
        return Err((
            EXIT_MOTORS,
            "position unknown: re-home, or `ctrvs hw unlock` once verified".into(),
        ));
    };
    let map = config.joint_map();
    let mut d_joint = JointVector::zeros();
    d_joint[index] = if index == 2 {
        delta.to_radians()
    } else {
        delta
    };
    let target = map.joint_from_motor(&at) + d_joint;
    let (lo, hi) = (config.motors.q_min[index], config.motors.q_max[index]);
    let shown = if index == 2 {
        target[2].to_degrees()
    } else {
        target[index]
    };
    if shown < lo - 1e-9 || shown > hi + 1e-9 {
        return Err((
            EXIT_BAD_INPUT,
            format!("{joint} target {shown:.3} is outside its limits {lo}..{hi}; nothing sent"),
        ));
    }
    // One move per max step (the decorator clamps each), until what is left
    // is below what the driver can send (GRBL: 0.0001 units per line).
    let mut remaining = map.motor_delta(&d_joint);
    let resolution = m.resolution_rad();
    let sendable = |left: &JointVector| {
        left.iter()
            .zip(resolution.iter())
            .any(|(l, r)| l.abs() > (r / 2.0).max(1e-6))
    };
    let mut last = start;
    let mut moved = false;
    // Until something moved, any request must go out or be reported unsent.
    while sendable(&remaining) || (!moved && remaining.norm() > 0.0) {
        let (commanded, s) = crate::hw::move_and_wait(&mut *m, &remaining, poll_every, timeout)
            .map_err(motors_err)?;
        last = s;
        if commanded.norm() < 1e-9 {
            // The target is within the limits, so a step that moves nothing
            // is the driver refusing to move (or a jog below its resolution):
            // never report it as done.
            return Err((EXIT_MOTORS, nothing_sent(config, index, &*m, &remaining)));
        }
        moved = true;
        remaining -= commanded;
        if let Some(why) = signalled() {
            return Err(why);
        }
    }
    if let Some(why) = signalled() {
        return Err(why);
    }
    print_status(config, &*m, &last, false);
    Ok(())
}

/// Why a jog ended with motion left to do: the driver sent nothing, either
/// because what is left is below what it can carry or because it refused.
fn nothing_sent(config: &Config, index: usize, m: &dyn Motors, remaining: &JointVector) -> String {
    let joint = JOINT_NAMES[index];
    let map = config.joint_map();
    let in_display_unit = |motor: &JointVector| {
        let joint_value = map.joint_delta(motor)[index];
        if index == 2 {
            joint_value.to_degrees()
        } else {
            joint_value
        }
    };
    let unit = if index == 2 { "deg" } else { "mm" };
    let left = in_display_unit(remaining);
    let smallest = in_display_unit(&m.resolution_rad());
    let why = if left.abs() < smallest / 2.0 {
        format!(
            "below the controller's resolution of {} {unit} per move",
            significant(smallest)
        )
    } else {
        "the controller took no motion (is its feed rate zero?)".to_string()
    };
    format!(
        "{} sent no motion for {joint} ({} {unit} still to go): {why}",
        m.describe(),
        significant(left)
    )
}

/// `v` to three significant digits, so that 0.00001 does not print as 0.0000.
fn significant(v: f64) -> String {
    let rounded: f64 = format!("{v:.2e}").parse().unwrap_or(v);
    format!("{rounded}")
}

fn stop(config: &Config) -> Outcome {
    let mut m = match open_and_stop(config) {
        Ok(m) => m,
        Err(e) => {
            if !take_the_port_over(config)? {
                return Err(motors_err(e));
            }
            open_and_stop(config).map_err(motors_err)?
        }
    };
    for n in m.notes() {
        crate::stdio::errln!("  {n}");
    }
    m.confirm_stopped().map_err(motors_err)?;
    let s = m.poll().map_err(motors_err)?;
    crate::stdio::outln!("stop confirmed");
    print_status(config, &*m, &s, false);
    Ok(())
}

/// A STOP must reach the motors also while another process has them: the
/// console, or `ctrvs hw jog`, holds the port exclusively, and a foot pedal
/// or an operator in a second SSH session runs `ctrvs-stop` exactly then.
/// Each such holder is ended by SIGTERM (it stops its motors first), or
/// killed if hung, so that this process can open the port and confirm the
/// stop on the wire itself. Whether the port was held and is free now.
fn take_the_port_over(config: &Config) -> Result<bool, (u8, String)> {
    if config.motors.driver != crate::config::MotorDriver::Grbl {
        return Ok(false);
    }
    #[cfg(unix)]
    {
        let port = &config.motors.port;
        let wait = crate::hw::port_holders::HOLDER_EXIT_WAIT;
        crate::hw::port_holders::end_holders(port, wait, &mut |line| {
            crate::stdio::errln!("  {line}");
        })
        .map_err(|why| (EXIT_MOTORS, format!("STOP not sent: {why}")))
    }
    #[cfg(not(unix))]
    Ok(false)
}

fn unlock(config: &Config) -> Outcome {
    let mut m = open(config)?;
    m.unlock().map_err(motors_err)?;
    let s = m.poll().map_err(motors_err)?;
    print_status(config, &*m, &s, false);
    Ok(())
}

fn home(config: &Config, timeout_s: f64) -> Outcome {
    let timeout = seconds("--timeout-s", timeout_s)?;
    let mut m = open(config)?;
    stop_on_signals(&*m);
    let homed = m.home(timeout);
    if let Some(why) = signalled() {
        return Err(why);
    }
    match homed.map_err(motors_err)? {
        Homing::Homed => {
            let s = m.poll().map_err(motors_err)?;
            print_status(config, &*m, &s, false);
        }
        Homing::NotApplicable(why) => crate::stdio::outln!("{why}"),
    }
    Ok(())
}

/// A signal during a jog or a homing cycle must not leave the controller
/// moving: a watcher thread fires the driver's thread-safe STOP on any of
/// [`STOP_SIGNALS`], then exits with its code. The handlers are registered
/// before this returns, so no early signal is missed.
fn stop_on_signals(m: &dyn Motors) {
    let Some(stopper) = m.stopper() else { return };
    let no_handler = |e: &dyn std::fmt::Display| {
        crate::stdio::errln!("ctrvs hw: no signal handler ({e}); Ctrl-C will not send STOP");
    };
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => return no_handler(&e),
    };
    #[cfg(unix)]
    let signals = {
        use tokio::signal::unix::{SignalKind, signal};
        let _guard = rt.enter();
        [
            SignalKind::interrupt(),
            SignalKind::terminate(),
            SignalKind::hangup(),
        ]
        .map(signal)
    };
    #[cfg(unix)]
    let mut signals = match signals {
        [Ok(a), Ok(b), Ok(c)] => [a, b, c],
        [Err(e), ..] | [_, Err(e), _] | [.., Err(e)] => return no_handler(&e),
    };
    let spawned = std::thread::Builder::new()
        .name("hw-signals".into())
        .spawn(move || {
            #[cfg(unix)]
            let got = rt.block_on(async {
                let [a, b, c] = &mut signals;
                tokio::select! {
                    Some(()) = a.recv() => Some(0),
                    Some(()) = b.recv() => Some(1),
                    Some(()) = c.recv() => Some(2),
                    else => None,
                }
            });
            #[cfg(not(unix))]
            let got = rt.block_on(tokio::signal::ctrl_c()).ok().map(|()| 0);
            let Some(index) = got else { return };
            SIGNALLED.store(index, Ordering::SeqCst);
            let (name, code) = STOP_SIGNALS[index];
            match stopper() {
                Ok(()) => crate::stdio::errln!("ctrvs hw: {name}: STOP sent"),
                Err(e) => crate::stdio::errln!("ctrvs hw: {name}: STOP failed: {e}"),
            }
            // Let the command see the motion end and return the code itself
            // (the controller has then provably read the byte); exit anyway
            // if it is stuck elsewhere.
            std::thread::sleep(Duration::from_secs(2));
            std::process::exit(i32::from(code));
        });
    if let Err(e) = spawned {
        no_handler(&e);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unusable_seconds_are_an_error_not_a_panic() {
        for s in [1e20, 1e308, -1.0, f64::NAN, f64::INFINITY] {
            let got = seconds("the step timeout", s);
            assert_eq!(got.as_ref().err().map(|e| e.0), Some(EXIT_BAD_INPUT), "{s}");
        }
        assert_eq!(seconds("x", 2.5), Ok(Duration::from_millis(2500)));
    }

    #[test]
    fn homing_timeout_parser_bounds_the_seconds() {
        assert_eq!(homing_timeout_s("60"), Ok(60.0));
        for bad in ["1e20", "0", "-5", "nan", "inf", "soon"] {
            assert!(homing_timeout_s(bad).is_err(), "{bad}");
        }
    }
}
