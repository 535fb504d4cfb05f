//! Supervision of the runtime's threads (safety invariant 5).
//!
//! Every worker (capture, detect, control, motors, and the watchdog task)
//! runs its body through [`Workers`]. A worker returns only when the
//! runtime asks it to quit; a panic, an error, or a return before quit is a
//! failure: the STOP latch trips with the worker's name and message (which
//! reaches the motors through the driver's stopper even when the motor
//! thread itself is the one that died), the failure is written to the run
//! log, and the UI loop is told so that it stops drawing and ends the
//! console with exit 70.

use std::any::Any;
use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

use tokio::sync::watch;

use super::SharedLog;
use super::safety::StopLatch;

/// A worker that failed, as the operator is told.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WorkerFailure {
    /// The worker's name ("capture", "detect", "control", "motors", ...).
    pub worker: String,
    /// What went wrong ("panicked: ...", "exited unexpectedly", ...).
    pub message: String,
}

impl WorkerFailure {
    /// The STOP reason: names the worker and what happened.
    pub fn reason(&self) -> String {
        format!("worker {} {}", self.worker, self.message)
    }
}

/// A failure to inject into one worker, for tests and the smoke test
/// (`CTRVS_FAULT=panic-in:NAME` or `exit-in:NAME`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum WorkerFault {
    /// The worker panics as it starts.
    PanicIn(String),
    /// The worker returns as it starts, without being asked to quit.
    ExitIn(String),
}

impl WorkerFault {
    /// Parses `panic-in:NAME` / `exit-in:NAME`; other texts are not worker faults.
    pub fn parse(text: &str) -> Option<WorkerFault> {
        if let Some(name) = text.strip_prefix("panic-in:") {
            return Some(WorkerFault::PanicIn(name.to_string()));
        }
        text.strip_prefix("exit-in:")
            .map(|name| WorkerFault::ExitIn(name.to_string()))
    }
}

/// Starts workers under supervision and collects the first failure.
#[derive(Clone)]
pub struct Workers {
    latch: StopLatch,
    log: SharedLog,
    quit: Arc<AtomicBool>,
    failure: Arc<watch::Sender<Option<WorkerFailure>>>,
    /// Set by the first failure; later ones are only logged.
    failed: Arc<AtomicBool>,
    fault: Option<WorkerFault>,
}

impl Workers {
    pub fn new(
        latch: StopLatch,
        log: SharedLog,
        quit: Arc<AtomicBool>,
        fault: Option<WorkerFault>,
    ) -> Self {
        Self {
            latch,
            log,
            quit,
            failure: Arc::new(watch::Sender::new(None)),
            failed: Arc::new(AtomicBool::new(false)),
            fault,
        }
    }

    /// Follows the first failure (None until a worker fails).
    pub fn failures(&self) -> watch::Receiver<Option<WorkerFailure>> {
        self.failure.subscribe()
    }

    /// Runs `run(&mut task)` on a thread named `ctrvs-NAME`. `Err` or a
    /// return before the runtime quits is a failure, and so is a panic.
    ///
    /// The task (and with it the channels it holds) is dropped only after
    /// its end was judged, so a worker downstream, which ends when its
    /// input channel closes, can never be reported before the cause.
    pub fn spawn<T: Send + 'static>(
        &self,
        name: &'static str,
        mut task: T,
        run: fn(&mut T) -> Result<(), String>,
    ) -> std::io::Result<JoinHandle<()>> {
        let me = self.clone();
        std::thread::Builder::new()
            .name(format!("ctrvs-{name}"))
            .spawn(move || {
                let outcome = std::panic::catch_unwind(AssertUnwindSafe(|| {
                    if me.skips_body(name) {
                        Ok(())
                    } else {
                        run(&mut task)
                    }
                }));
                me.judge(name, outcome);
                drop(task);
            })
    }

    /// Runs an async `body` on tokio under the same rules.
    pub fn spawn_task<F>(&self, name: &'static str, body: F)
    where
        F: std::future::Future<Output = ()> + Send + 'static,
    {
        use futures::FutureExt;
        let me = self.clone();
        tokio::spawn(async move {
            let run = async {
                if !me.skips_body(name) {
                    body.await;
                }
            };
            let outcome = AssertUnwindSafe(run).catch_unwind().await.map(Ok);
            me.judge(name, outcome);
        });
    }

    /// Records a failure: every one trips the latch (motors first); the
    /// first is written to the run log and then reaches the UI, so the run
    /// log holds it before the console ends; later ones are only logged.
    pub fn fail(&self, worker: &str, message: String) {
        let failure = WorkerFailure {
            worker: worker.to_string(),
            message,
        };
        let reason = failure.reason();
        tracing::error!("{reason}");
        self.latch.trip(&reason);
        if !self.failed.swap(true, Ordering::SeqCst) {
            self.log.event("STOPPED", &reason);
            self.failure.send_replace(Some(failure));
        }
    }

    fn judge(&self, name: &str, outcome: Result<Result<(), String>, Box<dyn Any + Send>>) {
        match outcome {
            Err(payload) => self.fail(name, format!("panicked: {}", panic_text(&*payload))),
            Ok(Err(e)) => self.fail(name, format!("failed: {e}")),
            Ok(Ok(())) if !self.quit.load(Ordering::SeqCst) => {
                self.fail(name, "exited unexpectedly".into());
            }
            Ok(Ok(())) => {}
        }
    }

    /// Carries out an injected fault for `name`: panics, or answers true
    /// when the worker is to return at once without doing its work.
    fn skips_body(&self, name: &str) -> bool {
        match &self.fault {
            Some(WorkerFault::PanicIn(n)) if n == name => {
                panic!("injected fault (CTRVS_FAULT=panic-in:{name})")
            }
            Some(WorkerFault::ExitIn(n)) => n == name,
            _ => false,
        }
    }
}

/// The message a panic was raised with.
pub fn panic_text(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(no message)".to_string()
    }
}
