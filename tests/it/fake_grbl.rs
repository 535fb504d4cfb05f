//! A fake GRBL 1.1 controller on the master side of a pty pair, written from
//! the documented protocol (not from our driver's code), with knobs for the
//! awkward parts: status fields in varying order, WPos + occasional WCO,
//! ALARM:3 after a reset in motion, lost `ok`s, garbage, silence, slow
//! replies (to exercise character counting) and ignored jog cancels.

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serialport::{SerialPort, TTYPort};

pub const BANNER: &str = "Grbl 1.1h ['$' for help]";

/// Behaviour switches; change them at any time through [`FakeGrbl::knobs`].
#[derive(Debug, Clone)]
pub struct Knobs {
    /// Answer nothing at all (a hung controller).
    pub silent: bool,
    /// Swallow this many `ok`s (lost replies).
    pub drop_oks: u32,
    /// Keep jogging through 0x85 and `!` (so STOP must escalate to a reset).
    pub ignore_stop: bool,
    /// Reject jogs with this `error:N`.
    pub error_on_jog: Option<u8>,
    /// Report `WPos` (plus `WCO` every few reports) instead of `MPos`.
    pub wpos_mode: bool,
    /// Work offset used in WPos mode.
    pub wco: [f64; 3],
    /// Delay before each `ok`, to keep lines in the RX buffer.
    pub ok_delay: Duration,
    /// Raw bytes to emit as soon as possible (garbage, ALARM pushes, ...).
    pub inject: Vec<u8>,
    /// `$100..$102`, `$110..$112` reported by `$$`.
    pub steps: [f64; 3],
    pub rates: [f64; 3],
    /// `$120..$122` reported by `$$`.
    pub accel: [f64; 3],
    /// Extra `$N=value` lines sent after the others by `$$`, verbatim (a
    /// later line overrides an earlier one): `$110=0`, `$111=nan`, ...
    pub raw_settings: Vec<String>,
    /// `$22`: homing enabled (`$H` homes to zero), else `error:5`.
    pub homing: bool,
    /// How long a homing cycle takes (zero: at once). Like GRBL's, the
    /// cycle answers no `?` and obeys only a soft reset (`ALARM:6`).
    pub homing_duration: Duration,
    /// The alarm a homing cycle ends with (switch not found: 9), if any.
    pub homing_fails: Option<u8>,
    /// Enter Hold:0 now, as the board's feed-hold button would.
    pub hold_now: bool,
    /// Act on a soft reset only this long after it arrives, answering
    /// polls and lines as before it meanwhile (a controller, or a starved
    /// simulator, that is slow to act on its input).
    pub reset_lag: Duration,
    /// A status poll of an earlier session is still unanswered: on the
    /// next bytes received, stall this long, answer that poll (a report of
    /// the state before those bytes), then read them. Zero: none.
    pub earlier_poll_stall: Duration,
}

impl Default for Knobs {
    fn default() -> Self {
        Self {
            silent: false,
            drop_oks: 0,
            ignore_stop: false,
            error_on_jog: None,
            wpos_mode: false,
            wco: [0.0; 3],
            ok_delay: Duration::ZERO,
            inject: Vec::new(),
            steps: [400.0, 400.0, 509.3],
            rates: [6000.0, 6000.0, 600.0],
            accel: [50.0, 50.0, 360.0],
            raw_settings: Vec::new(),
            homing: false,
            homing_duration: Duration::ZERO,
            homing_fails: None,
            hold_now: false,
            reset_lag: Duration::ZERO,
            earlier_poll_stall: Duration::ZERO,
        }
    }
}

/// What the fake saw.
#[derive(Debug, Default, Clone)]
pub struct Seen {
    pub lines: Vec<String>,
    pub realtime: Vec<(u8, Instant)>,
    /// Largest number of line bytes held unacknowledged (our RX buffer).
    pub max_rx_bytes: usize,
    pub resets_in_motion: u32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum State {
    Idle,
    Jog,
    Hold,
    Alarm,
    /// A homing cycle, until the instant given.
    Home(Instant),
}

struct Jog {
    from: [f64; 3],
    to: [f64; 3],
    start: Instant,
    duration: Duration,
}

struct Machine {
    state: State,
    pos: [f64; 3],
    jogs: VecDeque<[f64; 4]>,
    current: Option<Jog>,
    reports: u64,
}

impl Machine {
    fn update(&mut self, now: Instant) {
        loop {
            if let Some(j) = &self.current {
                let t = (now - j.start).as_secs_f64() / j.duration.as_secs_f64().max(1e-9);
                if t >= 1.0 {
                    self.pos = j.to;
                    self.current = None;
                } else {
                    for i in 0..3 {
                        self.pos[i] = j.from[i] + (j.to[i] - j.from[i]) * t;
                    }
                    return;
                }
            }
            match self.jogs.pop_front() {
                Some([x, y, z, f]) => {
                    let d = [x, y, z];
                    let len = d.iter().map(|v| v * v).sum::<f64>().sqrt();
                    let to = [self.pos[0] + x, self.pos[1] + y, self.pos[2] + z];
                    self.current = Some(Jog {
                        from: self.pos,
                        to,
                        start: now,
                        duration: Duration::from_secs_f64(len / f * 60.0),
                    });
                }
                None => {
                    if self.state == State::Jog {
                        self.state = State::Idle;
                    }
                    return;
                }
            }
        }
    }

    fn halt(&mut self) {
        self.current = None;
        self.jogs.clear();
        self.state = State::Idle;
    }
}

/// The fake controller; runs until dropped.
pub struct FakeGrbl {
    knobs: Arc<Mutex<Knobs>>,
    seen: Arc<Mutex<Seen>>,
    quit: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl FakeGrbl {
    /// A pty pair: the fake on the master, the slave returned for the driver.
    /// The banner is sent at once, as after a DTR reset.
    pub fn start(knobs: Knobs) -> (Self, TTYPort) {
        let (master, slave) = TTYPort::pair().expect("pty pair");
        (Self::on(master, knobs, true), slave)
    }

    /// Runs the fake on an already open master.
    pub fn on(mut master: TTYPort, knobs: Knobs, banner: bool) -> Self {
        let knobs = Arc::new(Mutex::new(knobs));
        let seen = Arc::new(Mutex::new(Seen::default()));
        let quit = Arc::new(AtomicBool::new(false));
        let _ = master.set_timeout(Duration::from_millis(2));
        let (k, s, q) = (knobs.clone(), seen.clone(), quit.clone());
        let thread = std::thread::spawn(move || run(master, &k, &s, &q, banner));
        Self {
            knobs,
            seen,
            quit,
            thread: Some(thread),
        }
    }

    pub fn knobs(&self) -> MutexGuard<'_, Knobs> {
        lock(&self.knobs)
    }

    pub fn seen(&self) -> Seen {
        lock(&self.seen).clone()
    }

    /// The jog lines (`$J=...`) received so far, in order.
    pub fn jog_lines(&self) -> Vec<String> {
        lock(&self.seen)
            .lines
            .iter()
            .filter(|l| l.starts_with("$J="))
            .cloned()
            .collect()
    }

    /// Real-time bytes received so far (cheap, for tight loops).
    pub fn realtime_len(&self) -> usize {
        lock(&self.seen).realtime.len()
    }

    /// The `i`-th real-time byte received and when.
    pub fn realtime_at(&self, i: usize) -> Option<(u8, Instant)> {
        lock(&self.seen).realtime.get(i).copied()
    }
}

impl Drop for FakeGrbl {
    fn drop(&mut self) {
        self.quit.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn fmt3(p: [f64; 3]) -> String {
    format!("{:.3},{:.3},{:.3}", p[0], p[1], p[2])
}

fn status(m: &mut Machine, k: &Knobs) -> String {
    m.reports += 1;
    let state = match m.state {
        State::Idle => "Idle",
        State::Jog => "Jog",
        State::Hold => "Hold:0",
        State::Alarm => "Alarm",
        State::Home(_) => "Home",
    };
    let pos = if k.wpos_mode {
        let w = [
            m.pos[0] - k.wco[0],
            m.pos[1] - k.wco[1],
            m.pos[2] - k.wco[2],
        ];
        format!("WPos:{}", fmt3(w))
    } else {
        format!("MPos:{}", fmt3(m.pos))
    };
    let wco = format!("WCO:{}", fmt3(k.wco));
    // Field order and presence vary, as with real $10 masks and refreshes.
    match m.reports % 4 {
        0 => format!("<{state}|{pos}|FS:0,0|{wco}>"),
        1 => format!("<{state}|FS:500,0|Ov:100,100,100|{pos}>"),
        2 => format!("<{state}|Bf:15,127|{pos}|FS:0,0|Pn:P>"),
        _ => format!("<{state}|{wco}|Ln:0|{pos}>"),
    }
}

/// Parses `$J=` independently of the driver: G91 and G21 required, X/Y/Z
/// optional, F required. `Err(N)` is the GRBL error code.
fn parse_jog(body: &str) -> Result<[f64; 4], u8> {
    let mut out = [0.0; 4];
    let (mut g91, mut feed) = (false, false);
    for word in body.split_whitespace() {
        let (l, v) = word.split_at_checked(1).ok_or(2u8)?;
        let num: f64 = v.parse().map_err(|_| 2u8)?;
        match l {
            "G" if num == 91.0 => g91 = true,
            "G" if num == 21.0 => {}
            "X" => out[0] = num,
            "Y" => out[1] = num,
            "Z" => out[2] = num,
            "F" => {
                out[3] = num;
                feed = true;
            }
            _ => return Err(16),
        }
    }
    if !feed || out[3] <= 0.0 {
        return Err(22);
    }
    if !g91 {
        return Err(16); // we only expect relative jogs
    }
    Ok(out)
}

fn run(
    mut port: TTYPort,
    knobs: &Mutex<Knobs>,
    seen: &Mutex<Seen>,
    quit: &AtomicBool,
    banner: bool,
) {
    let mut m = Machine {
        state: State::Idle,
        pos: [0.0; 3],
        jogs: VecDeque::new(),
        current: None,
        reports: 0,
    };
    let mut out: Vec<u8> = Vec::new();
    if banner {
        out.extend_from_slice(format!("\r\n{BANNER}\r\n").as_bytes());
    }
    let mut line = Vec::new();
    // A soft reset received and not yet acted on (`Knobs::reset_lag`).
    let mut reset_due: Option<Instant> = None;
    // Lines received and not yet answered: (bytes, answer due at, reply).
    let mut queue: VecDeque<(usize, Instant, Option<String>)> = VecDeque::new();
    let mut buf = [0u8; 256];
    while !quit.load(Ordering::SeqCst) {
        let now = Instant::now();
        m.update(now);
        let k = lock(knobs).clone();
        if reset_due.is_some_and(|due| now >= due) {
            reset_due = None;
            soft_reset(&mut m, &mut out, seen);
            queue.clear();
            line.clear();
        }
        if let State::Home(ends) = m.state
            && now >= ends
        {
            end_homing(&mut m, &mut out, k.homing_fails);
        }
        if k.hold_now {
            lock(knobs).hold_now = false;
            m.halt();
            m.state = State::Hold;
        }
        if !k.inject.is_empty() {
            out.extend_from_slice(&k.inject);
            lock(knobs).inject.clear();
        }
        let n = match port.read(&mut buf) {
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => 0,
            Err(_) => {
                std::thread::sleep(Duration::from_millis(2));
                0
            }
        };
        if n > 0 && !k.earlier_poll_stall.is_zero() {
            lock(knobs).earlier_poll_stall = Duration::ZERO;
            std::thread::sleep(k.earlier_poll_stall);
            let s = status(&mut m, &k);
            out.extend_from_slice(format!("{s}\r\n").as_bytes());
            let _ = port.write_all(&out);
            out.clear();
        }
        for &b in &buf[..n] {
            if k.silent {
                continue;
            }
            match b {
                b'?' if matches!(m.state, State::Home(_)) => {}
                0x18 if matches!(m.state, State::Home(_)) => {
                    lock(seen).realtime.push((b, Instant::now()));
                    end_homing(&mut m, &mut out, Some(6));
                    soft_reset(&mut m, &mut out, seen);
                }
                b'?' => {
                    let s = status(&mut m, &k);
                    out.extend_from_slice(format!("{s}\r\n").as_bytes());
                }
                0x85 | b'!' | 0x18 | b'~' => {
                    lock(seen).realtime.push((b, Instant::now()));
                    match b {
                        0x85 if !k.ignore_stop && m.state == State::Jog => m.halt(),
                        b'!' if !k.ignore_stop => match m.state {
                            State::Jog => m.halt(),
                            State::Idle => m.state = State::Hold,
                            _ => {}
                        },
                        b'~' if m.state == State::Hold => m.state = State::Idle,
                        0x18 if k.reset_lag.is_zero() => {
                            soft_reset(&mut m, &mut out, seen);
                            queue.clear();
                            line.clear();
                        }
                        0x18 => reset_due = Some(Instant::now() + k.reset_lag),
                        _ => {}
                    }
                }
                b'\r' => {}
                b'\n' => {
                    let text = String::from_utf8_lossy(&line).to_string();
                    let bytes = line.len() + 1;
                    line.clear();
                    lock(seen).lines.push(text.clone());
                    let reply = answer(&text, &mut m, &k);
                    queue.push_back((bytes, now + k.ok_delay, Some(reply)));
                    let held: usize = queue.iter().map(|q| q.0).sum();
                    let mut s = lock(seen);
                    s.max_rx_bytes = s.max_rx_bytes.max(held);
                }
                _ => line.push(b),
            }
        }
        // Answer lines in order once due (ok_delay models a busy planner).
        while let Some((_, due, _)) = queue.front() {
            if *due > Instant::now() || k.silent {
                break;
            }
            let Some((_, _, reply)) = queue.pop_front() else {
                break;
            };
            let Some(reply) = reply else { continue };
            if reply.ends_with("ok\r\n") && lock(knobs).drop_oks > 0 {
                lock(knobs).drop_oks -= 1;
                out.extend_from_slice(reply.trim_end_matches("ok\r\n").as_bytes());
                continue;
            }
            out.extend_from_slice(reply.as_bytes());
        }
        if !out.is_empty() {
            if port.write_all(&out).is_err() {
                std::thread::sleep(Duration::from_millis(2));
            }
            out.clear();
        }
    }
}

/// The end of a homing cycle: at zero, or in alarm with `fails`' code
/// before the `ok` of `$H`, as GRBL 1.1 answers.
fn end_homing(m: &mut Machine, out: &mut Vec<u8>, fails: Option<u8>) {
    match fails {
        Some(code) => {
            m.state = State::Alarm;
            out.extend_from_slice(format!("ALARM:{code}\r\n").as_bytes());
        }
        None => {
            m.state = State::Idle;
            m.pos = [0.0; 3];
        }
    }
    out.extend_from_slice(b"ok\r\n");
}

/// GRBL's soft reset: motion and the planner flushed, the banner sent;
/// a reset in motion loses the position (ALARM:3).
fn soft_reset(m: &mut Machine, out: &mut Vec<u8>, seen: &Mutex<Seen>) {
    let moving = m.state == State::Jog;
    m.current = None;
    m.jogs.clear();
    if moving {
        lock(seen).resets_in_motion += 1;
        m.state = State::Alarm;
        out.extend_from_slice(b"ALARM:3\r\n");
    } else if m.state != State::Alarm {
        m.state = State::Idle;
    }
    out.extend_from_slice(format!("\r\n{BANNER}\r\n").as_bytes());
    if m.state == State::Alarm {
        out.extend_from_slice(b"[MSG:'$H'|'$X' to unlock]\r\n");
    }
}

/// The reply text to one line (all lines of it, `\r\n`-terminated).
fn answer(text: &str, m: &mut Machine, k: &Knobs) -> String {
    if text.len() > 80 {
        return "error:11\r\n".into();
    }
    match text {
        "$I" => "[VER:1.1h.20190825:]\r\n[OPT:V,15,128]\r\nok\r\n".into(),
        // GRBL blocks `$$` during a cycle or hold ("takes too long to print").
        "$$" if matches!(m.state, State::Jog | State::Hold) => "error:8\r\n".into(),
        "$$" => {
            let mut s = String::new();
            for (n, v) in [
                (0, 10.0),
                (1, 25.0),
                (10, 1.0),
                (13, 0.0),
                (20, 0.0),
                (22, 0.0),
            ] {
                s.push_str(&format!("${n}={v}\r\n"));
            }
            for i in 0..3 {
                s.push_str(&format!("${}={:.3}\r\n", 100 + i, k.steps[i]));
            }
            for i in 0..3 {
                s.push_str(&format!("${}={:.3}\r\n", 110 + i, k.rates[i]));
            }
            for i in 0..3 {
                s.push_str(&format!("${}={:.3}\r\n", 120 + i, k.accel[i]));
            }
            for line in &k.raw_settings {
                s.push_str(&format!("{line}\r\n"));
            }
            s.push_str("ok\r\n");
            s
        }
        "$X" => {
            if m.state == State::Alarm {
                m.state = State::Idle;
                "[MSG:Caution: Unlocked]\r\nok\r\n".into()
            } else {
                "ok\r\n".into()
            }
        }
        "$H" if !k.homing => "error:5\r\n".into(),
        "$H" if k.homing_duration.is_zero() && k.homing_fails.is_none() => {
            m.halt();
            m.pos = [0.0; 3];
            "ok\r\n".into()
        }
        "$H" => {
            // Answered when the cycle ends (`end_homing`).
            m.halt();
            m.state = State::Home(Instant::now() + k.homing_duration);
            String::new()
        }
        "G4 P0" | "" => "ok\r\n".into(),
        t if t.starts_with("$J=") => {
            if matches!(m.state, State::Alarm | State::Hold) {
                return "error:9\r\n".into();
            }
            if let Some(code) = k.error_on_jog {
                return format!("error:{code}\r\n");
            }
            match parse_jog(&t[3..]) {
                Ok(j) => {
                    m.jogs.push_back(j);
                    m.state = State::Jog;
                    m.update(Instant::now());
                    "ok\r\n".into()
                }
                Err(code) => format!("error:{code}\r\n"),
            }
        }
        t if t.starts_with('$') => "error:3\r\n".into(),
        _ => "error:20\r\n".into(),
    }
}
