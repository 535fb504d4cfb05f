//! The serial link to a GRBL controller: one background thread reads and
//! parses every line and sends the periodic `?`; callers write lines under
//! GRBL's character-counting flow control and real-time bytes at any time.
//!
//! Why a thread: STOP must never wait behind a blocking read, and a silent
//! controller must be noticed even when nobody is calling `poll`. The writer
//! half of the port sits behind its own mutex, held only for one short
//! write, so a real-time byte goes out within microseconds of the call.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::io::{ErrorKind, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serialport::SerialPort;

use super::super::motors::MotorError;
use super::protocol::{
    GrblState, MAX_LINE_CHARS, MAX_REPLY_CHARS, RX_BUFFER_BYTES, Reply, StatusReport,
    alarm_loses_position, describe_alarm, describe_error, parse_line, realtime,
};
use crate::locks::lock;

/// How the link thread behaves.
#[derive(Debug, Clone)]
pub struct LinkOptions {
    /// Period of the background `?` query.
    pub poll_period: Duration,
    /// No valid line for this long (while watching) latches a link fault.
    pub silence_timeout: Duration,
    /// This many unparseable lines in a row latch a link fault.
    pub max_garbage_lines: u32,
    /// After a STOP, motion must end within this bound or the link sends a
    /// soft reset (and the position is marked unknown).
    pub stop_confirm: Duration,
}

/// How a STOP was sent, which decides how it is confirmed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopKind {
    /// `0x85`: a jog decelerates and is flushed; ends in Idle.
    JogCancel,
    /// `!` then, once `Hold:0`, a soft reset to flush the planner (GRBL keeps
    /// the position when reset after the hold completed).
    FeedHoldThenReset,
    /// `0x18` at once: the only stop a homing cycle obeys (GRBL then
    /// reports ALARM:6; the position was not referenced yet anyway).
    Reset,
}

#[derive(Debug)]
struct StopWatch {
    kind: StopKind,
    sent_at: Instant,
    reset_sent: bool,
    /// Reports in a row, since the STOP, that show no motion.
    calm_reports: u8,
}

/// Reports in a row without motion that confirm a STOP without a reset.
/// One is not enough: the first report after the STOP may answer a poll
/// made before the controller read it (GRBL answers any number of `?`
/// read before its next report with that one report, so at most one such
/// report is on its way), and show it idle before a motion that the STOP
/// then ends.
const CALM_REPORTS_TO_CONFIRM: u8 = 2;

/// The latest status report and when it arrived.
#[derive(Debug, Clone)]
pub struct Seen {
    pub report: StatusReport,
    pub at: Instant,
    pub seq: u64,
}

struct Pending {
    id: u64,
    bytes: usize,
    line: String,
    collected: Vec<String>,
}

/// Why a link call failed. Only [`LinkError::Fault`] means the link itself
/// is unusable; the others are about one line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinkError {
    /// The port failed, the controller fell silent or a reply went missing
    /// (the character count is wrong from then on): latched until a new link.
    #[error("{0}")]
    Fault(String),
    /// GRBL answered the line with `error:N`.
    #[error("`{line}` rejected: {}", describe_error(*code))]
    Rejected { line: String, code: u8 },
    /// The controller restarted before it answered the line.
    #[error("controller reset before replying to `{0}`")]
    ResetBeforeReply(String),
    /// Not sent: a line GRBL cannot take, or no room in its buffer in time.
    #[error("{0}")]
    NotSent(String),
}

impl From<LinkError> for MotorError {
    fn from(e: LinkError) -> Self {
        match e {
            LinkError::Fault(reason) => MotorError::Link(reason),
            other => MotorError::Refused(other.to_string()),
        }
    }
}

/// What a completed line got back: its info lines, or the reason it failed.
pub type LineResult = Result<Vec<String>, LinkError>;

/// Everything the link thread learns, shared with the driver.
#[derive(Default)]
pub struct LinkState {
    pending: VecDeque<Pending>,
    in_flight_bytes: usize,
    next_id: u64,
    done: HashMap<u64, LineResult>,
    pub status: Option<Seen>,
    status_seq: u64,
    pub last_wco: Option<[f64; 3]>,
    last_rx: Option<Instant>,
    /// The latest `ALARM:N`, described.
    pub alarm: Option<String>,
    /// Why the position can no longer be trusted, if it cannot.
    pub position_lost: Option<String>,
    pub banner: Option<String>,
    pub banner_seq: u64,
    pub settings: BTreeMap<u16, f64>,
    /// Recent push messages (`[MSG:..]`, alarms, garbage), newest last.
    pub messages: VecDeque<String>,
    garbage_run: u32,
    /// The latched link fault; cleared only by a new link.
    pub fault: Option<String>,
    stop: Option<StopWatch>,
    /// When motion was confirmed ended after the last STOP.
    pub stop_confirmed_at: Option<Instant>,
    /// A jog was sent and no Idle report seen since (set by the driver).
    pub jog_in_flight: bool,
    /// A homing cycle runs (set by the driver). GRBL then runs no real-time
    /// command but a reset (limits.c: "No time to run
    /// protocol_execute_realtime() in this loop"): it answers no `?`, so
    /// the silence watchdog waits, and a STOP is a soft reset at once (a
    /// jog cancel or a feed hold is ignored; on grbl-sim a Ctrl-C during
    /// `hw home` left the cycle seeking 150 mm to its end).
    pub homing: bool,
    polling: bool,
    watching: bool,
    shutdown: bool,
}

const MESSAGES_KEPT: usize = 32;

impl LinkState {
    fn note(&mut self, m: String) {
        if self.messages.len() >= MESSAGES_KEPT {
            self.messages.pop_front();
        }
        self.messages.push_back(m);
    }

    /// Latches a link fault (the first reason wins).
    pub fn latch(&mut self, reason: String) {
        if self.fault.is_none() {
            tracing::warn!("grbl link fault: {reason}");
            self.fault = Some(reason);
        }
    }

    /// Unacknowledged line bytes in GRBL's RX buffer, by our count.
    pub fn in_flight_bytes(&self) -> usize {
        self.in_flight_bytes
    }
}

struct Shared {
    state: Mutex<LinkState>,
    changed: Condvar,
    writer: Mutex<Option<Box<dyn SerialPort>>>,
    port_name: String,
    /// When the last STOP-class real-time byte left (its own lock: it is
    /// written while the state lock may be held).
    last_realtime_at: Mutex<Option<Instant>>,
    /// We sent a soft reset, so the next banner is expected (an atomic:
    /// it is set while the state lock may be held).
    expect_banner: AtomicBool,
}

/// `now + timeout`, saturating at a year: a huge timeout (a caller's
/// `--timeout-s`) waits long instead of panicking on `Instant` overflow.
pub(crate) fn deadline_after(timeout: Duration) -> Instant {
    const YEAR: Duration = Duration::from_secs(365 * 24 * 3600);
    let now = Instant::now();
    now.checked_add(timeout.min(YEAR)).unwrap_or(now)
}

/// The link: cheap handle to the shared state plus the reader thread.
pub struct Link {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl Link {
    /// Starts the reader thread on `port` (which must support `try_clone`).
    /// Polling and silence watching start off; see [`Link::start_watching`].
    pub fn start(
        mut port: Box<dyn SerialPort>,
        port_name: &str,
        options: LinkOptions,
        write_timeout: Duration,
    ) -> Result<Self, LinkError> {
        let fault = |e: String| LinkError::Fault(e);
        let mut reader = port.try_clone().map_err(|e| {
            fault(format!(
                "{port_name}: cannot clone the port for reading: {e}"
            ))
        })?;
        reader
            .set_timeout(Duration::from_millis(5))
            .map_err(|e| fault(format!("{port_name}: {e}")))?;
        port.set_timeout(write_timeout)
            .map_err(|e| fault(format!("{port_name}: {e}")))?;
        let shared = Arc::new(Shared {
            state: Mutex::new(LinkState::default()),
            changed: Condvar::new(),
            writer: Mutex::new(Some(port)),
            port_name: port_name.to_string(),
            last_realtime_at: Mutex::new(None),
            expect_banner: AtomicBool::new(false),
        });
        let thread_shared = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("ctrvs-link".into())
            .spawn(move || reader_loop(&thread_shared, &mut *reader, &options))
            .map_err(|e| fault(format!("cannot start the grbl link thread: {e}")))?;
        Ok(Self {
            shared,
            thread: Some(thread),
        })
    }

    pub fn port_name(&self) -> &str {
        &self.shared.port_name
    }

    /// Locks and returns the shared state (briefly!).
    pub fn state(&self) -> MutexGuard<'_, LinkState> {
        lock(&self.shared.state)
    }

    /// Turns on the periodic `?` and the silence watchdog (after the
    /// handshake: an Arduino's bootloader is silent for a second or two).
    pub fn start_watching(&self) {
        let mut s = self.state();
        s.polling = true;
        s.watching = true;
        s.last_rx = Some(Instant::now());
    }

    /// When the last STOP-class real-time byte (0x85, `!`, 0x18) was written.
    pub fn last_realtime_at(&self) -> Option<Instant> {
        *lock(&self.shared.last_realtime_at)
    }

    /// Writes real-time bytes at once, outside the character count.
    pub fn send_realtime(&self, bytes: &[u8]) -> Result<(), LinkError> {
        write_raw(&self.shared, bytes)
    }

    /// A cloneable handle that can STOP from any thread, without access to
    /// the driver (e.g. straight from the console's key handler).
    pub fn stop_handle(&self) -> StopHandle {
        StopHandle {
            shared: Arc::clone(&self.shared),
        }
    }

    /// STOP with the kind chosen from the last known state (see [`StopHandle::stop`]).
    pub fn stop_auto(&self) -> Result<(), LinkError> {
        self.stop_handle().stop()
    }

    /// Sends STOP bytes for `kind` and arms the confirmation watch.
    pub fn stop(&self, kind: StopKind) -> Result<(), LinkError> {
        stop_with(&self.shared, kind)
    }

    /// Queues one line under character counting and returns its id; waits up
    /// to `timeout` for room in GRBL's RX buffer.
    pub fn send_line(&self, line: &str, timeout: Duration) -> Result<u64, LinkError> {
        let bytes = line.len() + 1;
        if line.len() > MAX_LINE_CHARS || line.contains(['\n', '\r']) {
            return Err(LinkError::NotSent(format!(
                "refusing to send a {}-character line (GRBL accepts {MAX_LINE_CHARS})",
                line.len()
            )));
        }
        let deadline = deadline_after(timeout);
        let id = {
            let mut s = self.state();
            loop {
                if let Some(f) = &s.fault {
                    return Err(LinkError::Fault(f.clone()));
                }
                if s.in_flight_bytes + bytes <= RX_BUFFER_BYTES {
                    break;
                }
                let now = Instant::now();
                if now >= deadline {
                    return Err(LinkError::NotSent(format!(
                        "GRBL RX buffer still full after {} ms ({} bytes unacknowledged: lost replies?)",
                        timeout.as_millis(),
                        s.in_flight_bytes
                    )));
                }
                s = self
                    .shared
                    .changed
                    .wait_timeout(s, deadline - now)
                    .map(|(g, _)| g)
                    .unwrap_or_else(|p| p.into_inner().0);
            }
            let id = s.next_id;
            s.next_id += 1;
            s.in_flight_bytes += bytes;
            s.pending.push_back(Pending {
                id,
                bytes,
                line: line.to_string(),
                collected: Vec::new(),
            });
            id
        };
        let mut framed = Vec::with_capacity(bytes);
        framed.extend_from_slice(line.as_bytes());
        framed.push(b'\n');
        if let Err(e) = write_raw(&self.shared, &framed) {
            self.state().latch(e.to_string());
            self.shared.changed.notify_all();
            return Err(e);
        }
        Ok(id)
    }

    /// Waits for the reply to line `id`. A missing reply latches a fault:
    /// the character count is wrong from then on.
    pub fn wait_line(&self, id: u64, line: &str, timeout: Duration) -> LineResult {
        let deadline = deadline_after(timeout);
        let mut s = self.state();
        loop {
            if let Some(r) = s.done.remove(&id) {
                return r;
            }
            if let Some(f) = &s.fault {
                return Err(LinkError::Fault(f.clone()));
            }
            let now = Instant::now();
            if now >= deadline {
                let reason = format!(
                    "no reply to `{line}` within {} ms (lost reply or controller busy)",
                    timeout.as_millis()
                );
                s.latch(reason.clone());
                self.shared.changed.notify_all();
                return Err(LinkError::Fault(reason));
            }
            s = self
                .shared
                .changed
                .wait_timeout(s, deadline - now)
                .map(|(g, _)| g)
                .unwrap_or_else(|p| p.into_inner().0);
        }
    }

    /// Sends a line and waits for its `ok` (info lines returned) or error.
    pub fn command(&self, line: &str, timeout: Duration) -> LineResult {
        let id = self.send_line(line, timeout)?;
        self.wait_line(id, line, timeout)
    }

    /// Waits until `pred` holds on the state or `timeout` passes; returns
    /// whether it held.
    pub fn wait_until(&self, timeout: Duration, pred: impl Fn(&LinkState) -> bool) -> bool {
        let deadline = deadline_after(timeout);
        let mut s = self.state();
        loop {
            if pred(&s) {
                return true;
            }
            let now = Instant::now();
            if now >= deadline {
                return false;
            }
            s = self
                .shared
                .changed
                .wait_timeout(s, deadline - now)
                .map(|(g, _)| g)
                .unwrap_or_else(|p| p.into_inner().0);
        }
    }
}

impl Link {
    /// Stops the reader thread and closes the port (it is opened
    /// exclusively, so a reconnect must close it first). Idempotent.
    pub fn close(&mut self) {
        self.state().shutdown = true;
        if let Some(t) = self.thread.take() {
            // The thread wakes every read timeout (a few ms) and sees shutdown.
            let _ = t.join();
        }
        lock(&self.shared.writer).take();
        let mut s = self.state();
        s.latch(format!("link to {} closed", self.shared.port_name));
        drop(s);
        self.shared.changed.notify_all();
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        self.close();
    }
}

/// STOP from anywhere: jog cancel, or feed hold (then reset) when the
/// controller was last seen in a non-jog motion.
#[derive(Clone)]
pub struct StopHandle {
    shared: Arc<Shared>,
}

impl StopHandle {
    /// Writes the STOP byte now and arms the confirmation watch.
    pub fn stop(&self) -> Result<(), LinkError> {
        let kind = {
            let s = lock(&self.shared.state);
            let last = s.status.as_ref().map(|st| st.report.state);
            match last {
                _ if s.homing => StopKind::Reset,
                Some(GrblState::Run | GrblState::Hold(_) | GrblState::Home) if !s.jog_in_flight => {
                    StopKind::FeedHoldThenReset
                }
                _ => StopKind::JogCancel,
            }
        };
        stop_with(&self.shared, kind)
    }
}

fn stop_with(shared: &Shared, kind: StopKind) -> Result<(), LinkError> {
    let bytes: &[u8] = match kind {
        StopKind::JogCancel => &[realtime::JOG_CANCEL],
        StopKind::FeedHoldThenReset => &[realtime::FEED_HOLD],
        StopKind::Reset => &[realtime::SOFT_RESET],
    };
    let written = write_raw(shared, bytes);
    let mut s = lock(&shared.state);
    // A runtime that re-sends STOP every tick must not postpone the
    // escalation forever: an armed, unconfirmed watch keeps its clock.
    if s.stop.is_none() {
        s.stop = Some(StopWatch {
            kind,
            sent_at: Instant::now(),
            reset_sent: kind == StopKind::Reset,
            calm_reports: 0,
        });
        s.stop_confirmed_at = None;
    }
    drop(s);
    written
}

fn write_raw(shared: &Shared, bytes: &[u8]) -> Result<(), LinkError> {
    let mut w = lock(&shared.writer);
    let Some(port) = w.as_mut() else {
        return Err(LinkError::Fault(format!(
            "link to {} is closed",
            shared.port_name
        )));
    };
    let sent = port.write_all(bytes).and_then(|()| port.flush());
    drop(w);
    match sent {
        Ok(()) => {
            if bytes.contains(&realtime::SOFT_RESET) {
                shared.expect_banner.store(true, Ordering::SeqCst);
            }
            if bytes.iter().any(|b| {
                matches!(
                    *b,
                    realtime::JOG_CANCEL | realtime::FEED_HOLD | realtime::SOFT_RESET
                )
            }) {
                *lock(&shared.last_realtime_at) = Some(Instant::now());
            }
            Ok(())
        }
        Err(e) => Err(LinkError::Fault(format!(
            "write to {} failed: {e}",
            shared.port_name
        ))),
    }
}

fn reader_loop(shared: &Shared, reader: &mut dyn SerialPort, options: &LinkOptions) {
    let mut buf = [0u8; 512];
    let mut line: Vec<u8> = Vec::with_capacity(MAX_REPLY_CHARS);
    let mut next_poll = Instant::now();
    loop {
        let (polling, watching, shutdown) = {
            let s = lock(&shared.state);
            (s.polling, s.watching && !s.homing, s.shutdown)
        };
        if shutdown {
            return;
        }
        let now = Instant::now();
        if polling && now >= next_poll {
            next_poll = now + options.poll_period;
            // A failed `?` shows up as silence; the write error itself is
            // latched so the reason is the real one.
            if let Err(e) = write_raw(shared, &[realtime::STATUS]) {
                lock(&shared.state).latch(e.to_string());
                shared.changed.notify_all();
            }
        }
        match reader.read(&mut buf) {
            // End of file on a tty: nothing to read; do not spin on it.
            Ok(0) => std::thread::sleep(Duration::from_millis(1)),
            Ok(n) => {
                for &b in buf.get(..n).unwrap_or_default() {
                    if b == b'\n' {
                        handle_line(shared, &line, options);
                        line.clear();
                    } else if line.len() >= MAX_REPLY_CHARS {
                        // Overlong without a newline: noise, drop it whole.
                        handle_line(shared, b"\xff<overlong line>", options);
                        line.clear();
                    } else {
                        line.push(b);
                    }
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted
                ) => {}
            Err(e) => {
                let mut s = lock(&shared.state);
                s.latch(format!(
                    "read from {} failed: {e} (device unplugged? ctrvs does not reopen the port by itself: check it, then start ctrvs again)",
                    shared.port_name
                ));
                drop(s);
                shared.changed.notify_all();
                return;
            }
        }
        let mut s = lock(&shared.state);
        if watching
            && let Some(last) = s.last_rx
            && last.elapsed() > options.silence_timeout
        {
            let ms = options.silence_timeout.as_millis();
            s.latch(format!(
                "controller on {} silent for more than {ms} ms (no answer to `?`)",
                shared.port_name
            ));
            shared.changed.notify_all();
        }
        check_stop_deadline(shared, &mut s, options);
    }
}

fn check_stop_deadline(shared: &Shared, s: &mut LinkState, options: &LinkOptions) {
    let Some(w) = &s.stop else { return };
    if w.reset_sent || w.sent_at.elapsed() < options.stop_confirm {
        return;
    }
    let ms = options.stop_confirm.as_millis();
    tracing::warn!("grbl: motion did not end within {ms} ms of STOP; soft reset");
    if let Some(w) = s.stop.as_mut() {
        w.reset_sent = true;
    }
    let moving = s
        .status
        .as_ref()
        .is_none_or(|st| st.report.state.in_motion());
    if moving {
        s.position_lost = Some(format!(
            "soft reset in motion after STOP did not end motion within {ms} ms"
        ));
    }
    if let Err(e) = write_raw(shared, &[realtime::SOFT_RESET]) {
        s.latch(e.to_string());
    }
    shared.changed.notify_all();
}

fn handle_line(shared: &Shared, bytes: &[u8], options: &LinkOptions) {
    let reply = parse_line(bytes);
    let mut s = lock(&shared.state);
    if !matches!(reply, Reply::Garbage(_) | Reply::Empty) {
        s.last_rx = Some(Instant::now());
        s.garbage_run = 0;
    }
    match reply {
        Reply::Empty => {}
        Reply::Ok | Reply::Error(_) => match s.pending.pop_front() {
            Some(p) => {
                s.in_flight_bytes = s.in_flight_bytes.saturating_sub(p.bytes);
                let result = match reply {
                    Reply::Error(code) => Err(LinkError::Rejected { line: p.line, code }),
                    _ => Ok(p.collected),
                };
                s.done.insert(p.id, result);
            }
            None => s.note(format!("unexpected {reply:?} with no line pending")),
        },
        Reply::Alarm(code) => {
            let text = describe_alarm(code);
            if alarm_loses_position(code) {
                s.position_lost = Some(text.clone());
            }
            s.note(text.clone());
            s.alarm = Some(text);
        }
        Reply::Banner(text) => {
            // A (re)start: every pending line is gone, and so is the count.
            let lost: Vec<Pending> = s.pending.drain(..).collect();
            for p in lost {
                s.done
                    .insert(p.id, Err(LinkError::ResetBeforeReply(p.line)));
            }
            s.in_flight_bytes = 0;
            // A restart we did not ask for may be a power glitch or a
            // hardware reset, after which MPos reads 0 wherever the robot
            // stands: the position can no longer be trusted.
            let expected = shared.expect_banner.swap(false, Ordering::SeqCst);
            if s.watching && !expected {
                s.position_lost = Some(format!(
                    "controller restarted unexpectedly (`{text}` without a reset from ctrvs); home, or verify and unlock"
                ));
            }
            s.banner = Some(text);
            s.banner_seq += 1;
        }
        Reply::Status(report) => {
            if report.wco.is_some() {
                s.last_wco = report.wco;
            }
            if report.state != GrblState::Alarm {
                s.alarm = None;
            }
            confirm_stop(shared, &mut s, &report);
            s.status_seq += 1;
            let seq = s.status_seq;
            s.status = Some(Seen {
                report,
                at: Instant::now(),
                seq,
            });
        }
        Reply::Feedback(text) | Reply::Other(text) => {
            if let Some(p) = s.pending.front_mut() {
                p.collected.push(text.clone());
            }
            s.note(text);
        }
        Reply::Setting(n, v) => {
            if let Some(p) = s.pending.front_mut() {
                p.collected.push(format!("${n}={v}"));
            }
            s.settings.insert(n, v);
        }
        Reply::Garbage(text) => {
            s.garbage_run += 1;
            s.note(format!("garbage from controller: {text:?}"));
            if s.garbage_run >= options.max_garbage_lines {
                let run = s.garbage_run;
                s.latch(format!(
                    "{run} unparseable lines in a row from {} (wrong baud rate or not GRBL?), last: {text:?}",
                    shared.port_name
                ));
            }
        }
    }
    drop(s);
    shared.changed.notify_all();
}

fn confirm_stop(shared: &Shared, s: &mut LinkState, report: &StatusReport) {
    let Some(w) = s.stop.as_mut() else { return };
    w.calm_reports = if report.state.in_motion() {
        0
    } else {
        w.calm_reports.saturating_add(1)
    };
    let calm = w.calm_reports >= CALM_REPORTS_TO_CONFIRM;
    let Some(w) = &s.stop else { return };
    if w.reset_sent {
        // GRBL comes out of a reset Idle or in Alarm, never in Hold: a Hold
        // report is the answer to a poll sent before the reset took
        // effect (e.g. the controller was slow to read its input), so it
        // cannot confirm that the reset ended the motion.
        if !report.state.in_motion() && !matches!(report.state, GrblState::Hold(_)) {
            s.stop = None;
            s.stop_confirmed_at = Some(Instant::now());
        }
        return;
    }
    match (w.kind, report.state) {
        (StopKind::FeedHoldThenReset, GrblState::Hold(0)) => {
            // Hold complete: a reset now flushes the planner and keeps position.
            if let Some(w) = s.stop.as_mut() {
                w.reset_sent = true;
            }
            if let Err(e) = write_raw(shared, &[realtime::SOFT_RESET]) {
                s.latch(e.to_string());
            }
        }
        (_, state) if calm && !matches!(state, GrblState::Hold(_)) => {
            s.stop = None;
            s.stop_confirmed_at = Some(Instant::now());
        }
        (StopKind::JogCancel, GrblState::Hold(0)) if calm => {
            s.stop = None;
            s.stop_confirmed_at = Some(Instant::now());
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_latched_fault_is_a_link_error_for_the_driver() {
        let fault = LinkError::Fault("port gone".into());
        assert_eq!(
            MotorError::from(fault),
            MotorError::Link("port gone".into())
        );
        let rejected = LinkError::Rejected {
            line: "$J=G91X1F10".into(),
            code: 9,
        };
        let text = rejected.to_string();
        assert!(
            text.starts_with("`$J=G91X1F10` rejected: error:9"),
            "{text}"
        );
        assert_eq!(MotorError::from(rejected), MotorError::Refused(text));
        let reset = LinkError::ResetBeforeReply("$$".into());
        assert!(matches!(MotorError::from(reset), MotorError::Refused(_)));
    }
}
