//! The console's event loop: terminal input, runtime reports, signals and
//! the redraw tick, over any ratatui backend and any input stream (tests
//! inject keys and draw on `TestBackend`; the binary uses crossterm).
//!
//! Order of business (safety invariant 2): ctrl+c and the STOP keys are
//! checked first and trip the latch right here, before the app, its popups
//! or the keymap scopes see the key. Input is polled first (`biased`
//! select), so a queue of runtime reports cannot delay a STOP. Redraws
//! happen at most `redraw_every` and only when something changed.
//!
//! Pasted text never acts as keys (invariant 6): a bracketed paste is one
//! event, shown as "paste ignored", and a confirmation that arrives in the
//! same burst as the question it answers is refused (terminals without
//! bracketed paste deliver pasted text as a burst of keys microseconds
//! apart; no person answers a question that fast). A worker failure
//! (invariant 5) ends the loop at once, without drawing again.

use std::io;
use std::time::{Duration, Instant};

use crossterm::event::{Event, KeyEventKind};
use futures::{Stream, StreamExt};
use ratatui::Terminal;
use ratatui::backend::Backend;
use tokio::sync::mpsc;

use crate::keymap::{Action, Key, Keymap};
use crate::runtime::Runtime;
use crate::tui::app::{App, Input, Mode, RuntimeEvent};
use crate::tui::ui::{self, Theme, View};

/// A process signal, as the loop sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    Hup,
    Term,
    Int,
}

impl Signal {
    pub fn name(self) -> &'static str {
        match self {
            Signal::Hup => "SIGHUP (terminal or SSH session gone)",
            Signal::Term => "SIGTERM",
            Signal::Int => "SIGINT",
        }
    }
}

/// Why the loop ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Exit {
    /// The operator quit.
    Quit,
    Signal(Signal),
    /// Input or output to the terminal failed.
    TerminalLost(String),
    /// A runtime worker failed (its STOP reason); the console ends with exit 70.
    WorkerFailed(String),
}

/// The least time between a question appearing and a key that confirms it.
/// Pasted keys arrive microseconds apart, a person needs far longer than
/// this to read the question.
pub const CONFIRM_MIN_DELAY: Duration = Duration::from_millis(50);

/// Backends that can bracket a frame with synchronized-output marks
/// (DEC mode 2026); terminals without it ignore the sequence.
pub trait SyncOutput {
    fn begin_frame(&mut self) {}
    fn end_frame(&mut self) {}
}

impl SyncOutput for ratatui::backend::TestBackend {}

impl<W: io::Write> SyncOutput for ratatui::backend::CrosstermBackend<W> {
    fn begin_frame(&mut self) {
        let _ = crossterm::queue!(self, crossterm::terminal::BeginSynchronizedUpdate);
    }
    fn end_frame(&mut self) {
        let _ = crossterm::execute!(self, crossterm::terminal::EndSynchronizedUpdate);
    }
}

/// Everything the loop needs besides the terminal and its inputs.
pub struct Console {
    pub app: App,
    pub keymap: Keymap,
    pub runtime: Runtime,
    pub theme: Theme,
    pub limits: [(f64, f64); 3],
    pub redraw_every: Duration,
    /// The snapshot on screen when the display was frozen.
    frozen: Option<crate::runtime::telemetry::Snapshot>,
    /// The mode after every input, for whoever watches (tests, tools).
    mode_tx: tokio::sync::watch::Sender<Mode>,
    /// Fault injection for the smoke test: panic this long after the loop
    /// starts (from `CTRVS_FAULT=panic-after-ms:N`), to prove the panic path
    /// stops the motors, restores the terminal and exits with its code.
    pub inject_panic_after: Option<Duration>,
    /// When the open question (if any) appeared.
    question_since: Option<Instant>,
    /// Whether the events panel was told that the run log fails.
    record_failure_told: bool,
}

impl Console {
    pub fn new(
        config: &crate::config::Config,
        keymap: Keymap,
        runtime: Runtime,
        theme: Theme,
    ) -> Self {
        let l = config.motors.step_limits();
        let limits = [
            (l.q_min[0], l.q_max[0]),
            (l.q_min[1], l.q_max[1]),
            (l.q_min[2].to_degrees(), l.q_max[2].to_degrees()),
        ];
        Self {
            app: App::with_keys(config, crate::tui::app::KeyHints::from_keymap(&keymap)),
            keymap,
            runtime,
            theme,
            limits,
            redraw_every: Duration::from_secs_f64(1.0 / config.console.redraw_hz.clamp(1.0, 15.0)),
            frozen: None,
            mode_tx: tokio::sync::watch::Sender::new(Mode::Stopped),
            inject_panic_after: None,
            question_since: None,
            record_failure_told: false,
        }
    }

    fn apply(&mut self, input: Input) {
        let asked_before = self.app.question.is_some();
        let cmds = self.app.update(input);
        match (asked_before, self.app.question.is_some()) {
            (false, true) => self.question_since = Some(Instant::now()),
            (_, false) => self.question_since = None,
            (true, true) => {}
        }
        let mode = self.app.mode.word();
        for c in &cmds {
            self.runtime.apply(c, mode);
        }
        self.mode_tx.send_replace(self.app.mode);
    }

    /// Follows the app's mode as the loop changes it.
    pub fn watch_mode(&self) -> tokio::sync::watch::Receiver<Mode> {
        self.mode_tx.subscribe()
    }

    /// One key press. Returns an exit for ctrl+c.
    pub fn on_key(&mut self, ev: &crossterm::event::KeyEvent) -> Option<Exit> {
        self.runtime.heartbeat.beat();
        // Raw mode turns ctrl+c into a key; whatever the keymap says, it
        // stops the motors and quits, as SIGINT does.
        if Key::is_ctrl_c(ev) {
            self.on_signal(Signal::Int);
            return Some(Exit::Signal(Signal::Int));
        }
        let key = Key::from_event(ev)?;
        // STOP before anything else.
        if self.keymap.is_stop(&key) {
            self.runtime.stop("operator STOP key");
            self.apply(Input::Action(Action::Stop));
            return None;
        }
        let action = self.keymap.lookup(self.app.mode.scope(), &key);
        match action {
            Some(Action::Confirm) if self.confirm_too_soon() => {
                let line = format!(
                    "confirmation ignored: it came with the key before it (pasted?); press {key} again"
                );
                self.runtime.record_event(self.app.mode.word(), &line);
                self.apply(Input::Runtime(RuntimeEvent::Log(line)));
            }
            Some(a) => self.apply(Input::Action(a)),
            None => {
                if let Some(line) = self.wrong_mode_hint(&key) {
                    self.apply(Input::Runtime(RuntimeEvent::Log(line)));
                }
            }
        }
        None
    }

    /// For a key that other modes bind but this one does not: where it
    /// works, so that it never does nothing unseen (e.g. `i` while jogging).
    /// Not while a question waits for its answer (the popup says which keys
    /// answer), and not again for the same key in a row, so that a burst of
    /// keys cannot push the lines that matter out of the event log.
    fn wrong_mode_hint(&self, key: &Key) -> Option<String> {
        let elsewhere = self.keymap.modes_binding(key);
        if elsewhere.is_empty() || self.app.question.is_some() {
            return None;
        }
        let places: Vec<String> = elsewhere
            .iter()
            .map(|(scope, desc)| format!("{} ({desc})", scope.name().to_uppercase()))
            .collect();
        let line = format!(
            "{key} does nothing in {}; it works in {}",
            self.app.mode.word(),
            places.join(", ")
        );
        (self.app.log.back() != Some(&line)).then_some(line)
    }

    /// Whether a confirmation now would answer a question that appeared
    /// less than [`CONFIRM_MIN_DELAY`] ago.
    fn confirm_too_soon(&self) -> bool {
        self.question_since
            .is_some_and(|t| t.elapsed() < CONFIRM_MIN_DELAY)
    }

    /// Pasted text: never keys. Shown and recorded, nothing else.
    pub fn on_paste(&mut self, text: &str) {
        self.runtime.heartbeat.beat();
        let line = format!(
            "paste ignored ({} characters): the console takes typed keys only",
            text.chars().count()
        );
        self.runtime.record_event(self.app.mode.word(), &line);
        self.apply(Input::Runtime(RuntimeEvent::Log(line)));
    }

    /// A worker failed: the latch is already set (by its supervisor); the
    /// app shows STOPPED with the reason, and the loop ends.
    fn on_worker_failure(&mut self, reason: String) -> Exit {
        self.runtime.stop(&reason);
        self.apply(Input::Runtime(RuntimeEvent::Stopped(reason.clone())));
        Exit::WorkerFailed(reason)
    }

    /// A signal: stop the motors first, then the loop ends.
    pub fn on_signal(&mut self, s: Signal) {
        let reason = format!("signal: {}", s.name());
        self.runtime.stop(&reason);
        self.apply(Input::Runtime(RuntimeEvent::Stopped(reason)));
    }

    /// Brings the app in line with the latch (a watchdog may have tripped it).
    fn sync_latch(&mut self) {
        if self.runtime.latch.is_stopped() && self.app.mode != Mode::Stopped {
            let reason = self.runtime.latch.reason();
            self.apply(Input::Runtime(RuntimeEvent::Stopped(reason)));
        }
    }

    /// Says once, in the events panel, that the run log stopped writing
    /// (the status bar then shows REC FAILED). Returns whether it did.
    fn sync_recorder(&mut self) -> bool {
        if self.record_failure_told {
            return false;
        }
        let Some(f) = self.runtime.run_log().failure() else {
            return false;
        };
        self.record_failure_told = true;
        let line = format!("run log: write failed ({}): rows are being lost", f.error);
        self.apply(Input::Runtime(RuntimeEvent::Log(line)));
        true
    }

    /// Draws one frame.
    pub fn draw<B: Backend + SyncOutput>(&mut self, terminal: &mut Terminal<B>) -> io::Result<()> {
        // A frozen display keeps showing the snapshot it froze on (the
        // status bar and popups still follow the keys).
        let snap = match (&self.frozen, self.app.frozen) {
            (Some(s), true) => s.clone(),
            (_, frozen) => {
                let s = self.runtime.snapshot();
                self.frozen = frozen.then(|| s.clone());
                s
            }
        };
        let view = View {
            app: &self.app,
            snap: &snap,
            keymap: &self.keymap,
            theme: self.theme,
            limits: self.limits,
        };
        terminal.backend_mut().begin_frame();
        let r = terminal.draw(|f| ui::draw(f, &view)).map(|_| ());
        terminal.backend_mut().end_frame();
        r.map_err(|e| io::Error::other(e.to_string()))
    }

    /// Runs until quit, a signal, or the terminal is lost.
    pub async fn run<B, S>(
        &mut self,
        terminal: &mut Terminal<B>,
        mut input: S,
        mut signals: mpsc::Receiver<Signal>,
    ) -> Exit
    where
        B: Backend + SyncOutput,
        S: Stream<Item = io::Result<Event>> + Unpin,
    {
        let mut tick = tokio::time::interval(self.redraw_every);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let mut dirty = true;
        let panic_at = self
            .inject_panic_after
            .and_then(|d| std::time::Instant::now().checked_add(d));
        let mut failures = self.runtime.failures.clone();
        loop {
            // A failure reported before the loop started (or between turns).
            let failed = failures.borrow_and_update().as_ref().map(|f| f.reason());
            if let Some(reason) = failed {
                return self.on_worker_failure(reason);
            }
            tokio::select! {
                biased;
                ev = input.next() => match ev {
                    Some(Ok(Event::Key(k))) => {
                        if k.kind == KeyEventKind::Release {
                            continue;
                        }
                        if let Some(exit) = self.on_key(&k) {
                            return exit;
                        }
                        dirty = true;
                    }
                    Some(Ok(Event::Resize(_, _))) => {
                        let _ = terminal.autoresize();
                        dirty = true;
                    }
                    Some(Ok(Event::Paste(text))) => {
                        self.on_paste(&text);
                        dirty = true;
                    }
                    Some(Ok(_)) => {}
                    Some(Err(e)) => {
                        self.lost_terminal(&e.to_string());
                        return Exit::TerminalLost(e.to_string());
                    }
                    None => {
                        self.lost_terminal("input closed");
                        return Exit::TerminalLost("input closed".into());
                    }
                },
                Some(s) = signals.recv() => {
                    self.on_signal(s);
                    return Exit::Signal(s);
                }
                Ok(()) = failures.changed() => {}
                Some(ev) = self.runtime.events.recv() => {
                    self.apply(Input::Runtime(ev));
                    dirty = true;
                }
                _ = tick.tick() => {
                    if panic_at.is_some_and(|t| std::time::Instant::now() >= t) {
                        panic!("injected panic (CTRVS_FAULT)");
                    }
                    self.runtime.heartbeat.beat();
                    self.sync_latch();
                    if self.sync_recorder() {
                        dirty = true;
                    }
                    let changed = self.runtime.changed();
                    if dirty || (changed && !self.app.frozen) {
                        if let Err(e) = self.draw(terminal) {
                            self.lost_terminal(&e.to_string());
                            return Exit::TerminalLost(e.to_string());
                        }
                        dirty = false;
                    }
                }
            }
            if self.app.quit {
                let _ = self.draw(terminal);
                return Exit::Quit;
            }
        }
    }

    fn lost_terminal(&mut self, why: &str) {
        let reason = format!("terminal lost: {why}");
        self.runtime.stop(&reason);
        self.apply(Input::Runtime(RuntimeEvent::Stopped(reason)));
    }
}
