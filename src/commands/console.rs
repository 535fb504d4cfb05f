//! `ctrvs` (no subcommand): the operator console.
//!
//! Sets up logging to a file (never the screen), the terminal (raw mode,
//! alternate screen, bracketed paste, no mouse capture), the runtime on the
//! mock rig or the configured hardware, signal handlers and a panic hook.
//! Whatever ends the session (quit, SIGHUP, SIGTERM, SIGINT, a panic, a
//! failed worker, a lost terminal), the order is the same: stop the motors
//! first, then stop drawing and restore the terminal, then the run log
//! (already flushed row by row), then a distinct exit code.

use std::io::{self, IsTerminal};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::Duration;

use crossterm::event::EventStream;
use crossterm::terminal::{self, EnterAlternateScreen, LeaveAlternateScreen};
use ratatui::Terminal;
use ratatui::backend::CrosstermBackend;
use tokio::sync::mpsc;

use super::EXIT_BAD_INPUT;
use crate::config::Config;
use crate::hw::MockRig;
use crate::runtime::workers::{WorkerFault, Workers, panic_text};
use crate::runtime::{RigParts, Runtime, SimFrames, open_run_log};
use crate::tui::event::{Console, Exit, Signal};
use crate::tui::ui::Theme;

/// Exit codes, one per way a session can end.
pub const EXIT_QUIT: u8 = 0;
pub const EXIT_PANIC: u8 = 70;
pub const EXIT_TERMINAL_LOST: u8 = 74;
pub const EXIT_SIGHUP: u8 = 129;
pub const EXIT_SIGINT: u8 = 130;
pub const EXIT_SIGTERM: u8 = 143;
/// The runtime could not start (camera, motors, run log).
pub const EXIT_START_FAILED: u8 = 3;

/// The supervisor the panic hook reports to: it trips the latch (and so the
/// motors) before anything else, and ends the UI loop.
static PANIC_SINK: OnceLock<Workers> = OnceLock::new();
/// Whether the console owns the terminal: then nothing may print to it.
static TERMINAL_IN_USE: AtomicBool = AtomicBool::new(false);
/// The first panic's full text, printed once the terminal is restored.
static PANIC_REPORT: Mutex<Option<String>> = Mutex::new(None);

/// The exit code for how the loop ended.
pub fn exit_code(exit: &Exit) -> u8 {
    match exit {
        Exit::Quit => EXIT_QUIT,
        Exit::Signal(Signal::Hup) => EXIT_SIGHUP,
        Exit::Signal(Signal::Int) => EXIT_SIGINT,
        Exit::Signal(Signal::Term) => EXIT_SIGTERM,
        Exit::TerminalLost(_) => EXIT_TERMINAL_LOST,
        Exit::WorkerFailed(_) => EXIT_PANIC,
    }
}

fn restore_terminal() {
    let _ = terminal::disable_raw_mode();
    let _ = crossterm::execute!(
        io::stdout(),
        crossterm::terminal::EndSynchronizedUpdate,
        crossterm::event::DisableBracketedPaste,
        LeaveAlternateScreen,
        crossterm::cursor::Show
    );
    TERMINAL_IN_USE.store(false, Ordering::SeqCst);
    if let Some(report) = crate::runtime::safety::lock(&PANIC_REPORT).take() {
        crate::stdio::errln!("ctrvs: {report}");
    }
}

/// Panics on any thread from now on go to `workers` (the first runtime wins).
pub fn report_panics_to(workers: Workers) {
    let _ = PANIC_SINK.set(workers);
}

/// Any thread's panic, including threads the runtime did not start (a
/// driver's link thread): the supervisor trips the latch, which stops the
/// motors through the driver's stopper, and ends the UI loop. The hook
/// never draws or prints while the console owns the terminal; the main
/// thread restores it after the UI loop has stopped, then prints the report.
pub fn install_panic_hook() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        // Workers are named ctrvs-NAME; the main thread runs the UI loop.
        let thread = match std::thread::current().name() {
            Some("main") => "ui".to_string(),
            Some(n) => n.strip_prefix("ctrvs-").unwrap_or(n).to_string(),
            None => "unnamed".to_string(),
        };
        if let Some(workers) = PANIC_SINK.get() {
            workers.fail(&thread, format!("panicked: {}", panic_text(info.payload())));
        }
        tracing::error!("panic in thread {thread}: {info}");
        if TERMINAL_IN_USE.load(Ordering::SeqCst) {
            let mut report = crate::runtime::safety::lock(&PANIC_REPORT);
            if report.is_none() {
                *report = Some(format!("panic in thread {thread}: {info}").replace('\n', " "));
            }
        } else {
            previous(info);
        }
    }));
}

fn init_logging(config: &Config) -> Option<tracing_appender::non_blocking::WorkerGuard> {
    let dir = &config.record.dir;
    std::fs::create_dir_all(dir).ok()?;
    let appender = tracing_appender::rolling::never(dir, "ctrvs-console.log");
    let (writer, guard) = tracing_appender::non_blocking(appender);
    tracing_subscriber::fmt()
        .with_writer(writer)
        .with_ansi(false)
        .try_init()
        .ok()?;
    Some(guard)
}

pub fn run(config: &Config) -> ExitCode {
    let keymap = match super::keys::keymap_for(config) {
        Ok(k) => k,
        Err(e) => {
            crate::stdio::errln!("ctrvs: keymap: {e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    if !io::stdout().is_terminal() {
        // `ssh bench ctrvs` runs it without a terminal; say how to get one.
        crate::stdio::errln!(
            "ctrvs: the console needs a terminal (stdout is not a tty; over SSH: ssh -t HOST ctrvs)"
        );
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    let _log_guard = init_logging(config);
    let parts = match RigParts::build(config, &MockRig::new(config), SimFrames::Rendered) {
        Ok(p) => RigParts {
            fault: std::env::var("CTRVS_FAULT")
                .ok()
                .and_then(|f| WorkerFault::parse(&f)),
            ..p
        },
        Err(e) => {
            crate::stdio::errln!("ctrvs: {e}");
            return ExitCode::from(EXIT_START_FAILED);
        }
    };
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            crate::stdio::errln!("ctrvs: tokio: {e}");
            return ExitCode::from(EXIT_START_FAILED);
        }
    };
    install_panic_hook();
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        rt.block_on(session(config, keymap, parts))
    }));
    match result {
        Ok(Ok((exit, summary))) => {
            if !summary.is_empty() {
                crate::stdio::errln!("{summary}");
            }
            ExitCode::from(exit_code(&exit))
        }
        Ok(Err(e)) => {
            restore_terminal();
            crate::stdio::errln!("ctrvs: {e:#}");
            ExitCode::from(EXIT_START_FAILED)
        }
        Err(_) => {
            restore_terminal();
            crate::stdio::errln!(
                "ctrvs: the console panicked: motors were stopped; see the run log"
            );
            ExitCode::from(EXIT_PANIC)
        }
    }
}

async fn session(
    config: &Config,
    keymap: crate::keymap::Keymap,
    parts: RigParts,
) -> anyhow::Result<(Exit, String)> {
    let log = open_run_log(config, None)?;
    let runtime = Runtime::start(config, parts, log)?;
    report_panics_to(runtime.workers());
    let (sig_tx, sig_rx) = mpsc::channel(4);
    spawn_signal_forwarders(sig_tx)?;

    terminal::enable_raw_mode()?;
    TERMINAL_IN_USE.store(true, Ordering::SeqCst);
    let mut stdout = io::stdout();
    crossterm::execute!(
        stdout,
        EnterAlternateScreen,
        crossterm::event::EnableBracketedPaste,
        crossterm::cursor::Hide
    )?;
    let mut terminal = Terminal::new(CrosstermBackend::new(stdout))?;
    terminal.clear()?;

    let mut console = Console::new(
        config,
        keymap,
        runtime,
        Theme::from_env(config.console.camera_colors, config.console.glyphs, || {
            crate::tui::utf8_probe::terminal_decodes_utf8(&mut io::stdout())
        }),
    );
    console.inject_panic_after = std::env::var("CTRVS_FAULT")
        .ok()
        .and_then(|f| f.strip_prefix("panic-after-ms:")?.parse().ok())
        .map(Duration::from_millis);
    let exit = console.run(&mut terminal, EventStream::new(), sig_rx).await;

    // Motors first (the loop already tripped the latch on every way out).
    let record = console.runtime.snapshot().record_path;
    let run_log = console.runtime.run_log();
    let reason = console.runtime.latch.reason();
    console.runtime.shutdown(Duration::from_millis(500));
    // Forgotten, not dropped: ratatui's drop shows the cursor and, when
    // that fails (a dead pty after a hang-up), `eprintln!`s, which panics
    // there. `restore_terminal` shows the cursor itself and ignores errors.
    std::mem::forget(terminal);
    restore_terminal();
    let mut summary = format!(
        "ctrvs: {}",
        match &exit {
            Exit::Quit => "quit; motors stopped".to_string(),
            Exit::Signal(s) => format!("{}: motors stopped", s.name()),
            Exit::TerminalLost(e) => format!("terminal lost ({e}): motors stopped"),
            Exit::WorkerFailed(reason) => format!("{reason}: motors stopped"),
        }
    );
    if !reason.is_empty() && !matches!(exit, Exit::Quit | Exit::WorkerFailed(_)) {
        summary.push_str(&format!(" ({reason})"));
    }
    if let Some(p) = record {
        summary.push_str(&format!("; run log {p}"));
    }
    if let Some(f) = run_log.failure() {
        summary.push_str(&format!(
            " INCOMPLETE: {} rows not written ({})",
            f.lost_rows, f.error
        ));
    }
    // Also in the console log: after a hang-up nobody sees stderr.
    tracing::info!("{summary}");
    Ok((exit, summary))
}

fn spawn_signal_forwarders(tx: mpsc::Sender<Signal>) -> io::Result<()> {
    use tokio::signal::unix::{SignalKind, signal};
    for (kind, s) in [
        (SignalKind::hangup(), Signal::Hup),
        (SignalKind::terminate(), Signal::Term),
        (SignalKind::interrupt(), Signal::Int),
    ] {
        let mut stream = signal(kind)?;
        let tx = tx.clone();
        tokio::spawn(async move {
            while stream.recv().await.is_some() {
                if tx.try_send(s).is_err() {
                    break;
                }
            }
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_way_out_has_its_own_exit_code() {
        let exits = [
            Exit::Quit,
            Exit::Signal(Signal::Hup),
            Exit::Signal(Signal::Int),
            Exit::Signal(Signal::Term),
            Exit::TerminalLost("x".into()),
        ];
        let mut codes: Vec<u8> = exits.iter().map(exit_code).collect();
        codes.extend([EXIT_PANIC, EXIT_START_FAILED, EXIT_BAD_INPUT]);
        assert_eq!(exit_code(&Exit::WorkerFailed("x".into())), EXIT_PANIC);
        let n = codes.len();
        codes.sort_unstable();
        codes.dedup();
        assert_eq!(codes.len(), n, "exit codes collide: {codes:?}");
        assert_eq!(exit_code(&Exit::Quit), 0);
    }
}
