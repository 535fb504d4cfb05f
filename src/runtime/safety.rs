//! The STOP latch and the UI heartbeat: the only code that may clear a stop.
//!
//! Tripping sets the latch, disarms, calls the driver's thread-safe stopper
//! (the real-time stop byte leaves at once, whatever the motor thread is
//! blocked on: safety invariant 7), and sends on the stop channel that the
//! motor thread reads before any queued command, so the motor thread then
//! confirms the stop and escalates as it must.
//! Clearing needs the operator's confirmation (the app asks) and only
//! permits arming again: it never arms by itself.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex, MutexGuard, TryLockError};
use std::time::{Duration, Instant};

use super::api::STARTUP_REASON;
use crate::hw::Stopper;

/// How long a trip waits for a move that is leaving the process right now.
/// Waiting puts the stop byte after the move on the wire, so the stop ends
/// it; the wait is bounded so that a move stuck in a slow reply never holds
/// the stop back (then the motor thread stops again once the move returns).
const GATE_WAIT: Duration = Duration::from_millis(1);
/// A move that has held the gate longer than this is waiting on the
/// controller (its reply), not handing bytes to the OS: a trip then does not
/// wait at all, so the stop byte leaves at once.
const GATE_BUSY_SENDING: Duration = Duration::from_micros(200);

/// Why the motors are stopped when the operator disarms.
pub const DISARM_REASON: &str = "disarmed by the operator";

/// A request on the stop channel; carries the reason for the motor log.
#[derive(Debug, Clone, PartialEq)]
pub struct StopRequest {
    pub reason: String,
    pub at: Instant,
    /// A STOP (the latch set) rather than a disarm (motion ended, no latch).
    pub latched: bool,
}

struct Inner {
    stopped: AtomicBool,
    armed: AtomicBool,
    reason: Mutex<String>,
    /// Trips and disarms so far: the [`StopEpoch`] counter.
    ends: AtomicU64,
    stop_tx: Mutex<Sender<StopRequest>>,
    stopper: Mutex<Option<Stopper>>,
    /// Held while a move is checked against the latch and sent.
    motion_gate: Mutex<()>,
    /// When the gate was last taken, µs after `created`; 0 while free.
    gate_taken_us: AtomicU64,
    created: Instant,
}

/// Which STOP or disarm a motion was asked for after: how many there had
/// been when the operator asked. Motion asked for before a STOP or a disarm
/// must never happen after it, not even once the STOP is cleared and the
/// console armed again while that motion was still on its way (a slow
/// link): every move carries the epoch it was asked in, and a STOP or
/// disarm since refuses or ends it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StopEpoch(u64);

impl StopEpoch {
    /// Motion asked for while no motion was allowed: it never gets to move.
    const NEVER: StopEpoch = StopEpoch(u64::MAX);
}

/// The STOP latch, shared by every task. Cheap to clone.
#[derive(Clone)]
pub struct StopLatch {
    inner: Arc<Inner>,
}

impl StopLatch {
    /// A latch that starts set (invariant 1) and the receiving end of its stop channel.
    pub fn new() -> (StopLatch, Receiver<StopRequest>) {
        let (tx, rx) = channel();
        let latch = StopLatch {
            inner: Arc::new(Inner {
                stopped: AtomicBool::new(true),
                armed: AtomicBool::new(false),
                reason: Mutex::new(STARTUP_REASON.into()),
                ends: AtomicU64::new(0),
                stop_tx: Mutex::new(tx),
                stopper: Mutex::new(None),
                motion_gate: Mutex::new(()),
                gate_taken_us: AtomicU64::new(0),
                created: Instant::now(),
            }),
        };
        (latch, rx)
    }

    /// Every later trip also calls `stopper` on the tripping thread.
    pub fn connect_stopper(&self, stopper: Stopper) {
        *lock(&self.inner.stopper) = Some(stopper);
    }

    /// Sets the latch, disarms, stops the motors through the stopper and
    /// sends the stop to the motor thread. Every trip is sent, even when
    /// already latched: a second STOP must reach the motors again. The
    /// first reason is kept while latched.
    pub fn trip(&self, reason: &str) {
        let was = self.inner.stopped.swap(true, Ordering::SeqCst);
        self.inner.armed.store(false, Ordering::SeqCst);
        if !was {
            *lock(&self.inner.reason) = reason.to_string();
        }
        self.end_motion(reason, true);
    }

    /// Ends what moves and what was asked for so far (a new epoch), stops
    /// the motors through the stopper and sends the stop to the motor
    /// thread; `latched` tells it a STOP from a disarm.
    fn end_motion(&self, reason: &str, latched: bool) {
        self.inner.ends.fetch_add(1, Ordering::SeqCst);
        let req = StopRequest {
            reason: reason.to_string(),
            at: Instant::now(),
            latched,
        };
        // Cloned out so that a slow write never holds the lock.
        let stopper = lock(&self.inner.stopper).clone();
        if let Some(stop_now) = stopper {
            let gate = if self.gate_held_for() < GATE_BUSY_SENDING {
                wait_briefly(&self.inner.motion_gate, GATE_WAIT)
            } else {
                None
            };
            if let Err(e) = stop_now() {
                // The motor thread's own stop reports and escalates the fault.
                tracing::warn!("direct stop ({reason}): {e}");
            }
            drop(gate);
        }
        // A closed channel means the motor thread is gone (its supervisor
        // reports that); the latch, if set, still holds.
        let _ = lock(&self.inner.stop_tx).send(req);
    }

    pub fn is_stopped(&self) -> bool {
        self.inner.stopped.load(Ordering::SeqCst)
    }

    pub fn is_armed(&self) -> bool {
        self.inner.armed.load(Ordering::SeqCst)
    }

    /// Motion is allowed only armed and not stopped (invariant 1).
    pub fn may_move(&self) -> bool {
        !self.is_stopped() && self.is_armed()
    }

    /// The epoch now (what a move in flight is checked against).
    pub fn epoch(&self) -> StopEpoch {
        StopEpoch(self.inner.ends.load(Ordering::SeqCst))
    }

    /// The epoch that motion asked for now belongs to: none that can move
    /// unless motion is allowed now. (A key pressed just after a STOP, before
    /// the console showed it, must not carry the STOP's new epoch into a
    /// queue that a quick re-arm would then let through.) The epoch is
    /// read before the check, so a STOP between the two still ends it.
    pub fn epoch_for_motion(&self) -> StopEpoch {
        let now = self.epoch();
        if self.may_move() {
            now
        } else {
            StopEpoch::NEVER
        }
    }

    /// Whether motion asked for in `epoch` may still happen: allowed now
    /// ([`Self::may_move`]) and no STOP or disarm since it was asked for.
    pub fn may_move_for(&self, epoch: StopEpoch) -> bool {
        self.may_move() && self.epoch() == epoch
    }

    /// Runs `send` (a move asked for in `epoch`, leaving the process) only if
    /// [`Self::may_move_for`], atomically with respect to the start of a
    /// trip: a trip either comes before the check (the move is refused) or
    /// its stop follows the move.
    pub fn with_motion_permit<R>(&self, epoch: StopEpoch, send: impl FnOnce() -> R) -> Option<R> {
        let _gate = lock(&self.inner.motion_gate);
        let now_us = self.micros_since_created().max(1);
        self.inner.gate_taken_us.store(now_us, Ordering::SeqCst);
        let sent = self.may_move_for(epoch).then(send);
        self.inner.gate_taken_us.store(0, Ordering::SeqCst);
        sent
    }

    fn micros_since_created(&self) -> u64 {
        u64::try_from(self.inner.created.elapsed().as_micros()).unwrap_or(u64::MAX)
    }

    /// How long the current move has held the gate (zero when free).
    fn gate_held_for(&self) -> Duration {
        match self.inner.gate_taken_us.load(Ordering::SeqCst) {
            0 => Duration::ZERO,
            taken => Duration::from_micros(self.micros_since_created().saturating_sub(taken)),
        }
    }

    /// Why the latch is set (empty when clear).
    pub fn reason(&self) -> String {
        lock(&self.inner.reason).clone()
    }

    /// Clears the latch after the operator confirmed; stays disarmed.
    pub fn clear_confirmed(&self) {
        self.inner.armed.store(false, Ordering::SeqCst);
        lock(&self.inner.reason).clear();
        self.inner.stopped.store(false, Ordering::SeqCst);
    }

    /// Arms; refused while the latch is set.
    pub fn arm(&self) -> Result<(), String> {
        if self.is_stopped() {
            return Err("refused to arm: STOP is latched".into());
        }
        self.inner.armed.store(true, Ordering::SeqCst);
        Ok(())
    }

    /// Disarms and ends what moves and what was asked for so far, like a
    /// STOP but without the latch: the console shows DISARMED, so nothing
    /// may go on moving, and arming again must not bring it back.
    pub fn disarm(&self) {
        self.inner.armed.store(false, Ordering::SeqCst);
        self.end_motion(DISARM_REASON, false);
    }
}

/// The UI's heartbeat: the UI loop beats it, the supervisor checks its age.
#[derive(Clone)]
pub struct Heartbeat {
    base: Instant,
    last_us: Arc<AtomicU64>,
}

impl Default for Heartbeat {
    fn default() -> Self {
        Self::new()
    }
}

impl Heartbeat {
    pub fn new() -> Self {
        Self {
            base: Instant::now(),
            last_us: Arc::new(AtomicU64::new(0)),
        }
    }

    pub fn beat(&self) {
        let us = u64::try_from(self.base.elapsed().as_micros()).unwrap_or(u64::MAX);
        self.last_us.store(us, Ordering::SeqCst);
    }

    /// Milliseconds since the last beat (since creation when never beaten).
    pub fn age_ms(&self) -> u64 {
        let now = u64::try_from(self.base.elapsed().as_micros()).unwrap_or(u64::MAX);
        now.saturating_sub(self.last_us.load(Ordering::SeqCst)) / 1000
    }
}

/// The lock, if it can be had within `patience`.
fn wait_briefly<T>(m: &Mutex<T>, patience: Duration) -> Option<MutexGuard<'_, T>> {
    let deadline = Instant::now() + patience;
    loop {
        match m.try_lock() {
            Ok(g) => return Some(g),
            Err(TryLockError::Poisoned(p)) => return Some(p.into_inner()),
            Err(TryLockError::WouldBlock) if Instant::now() < deadline => std::thread::yield_now(),
            Err(TryLockError::WouldBlock) => return None,
        }
    }
}

pub(crate) use crate::locks::lock;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_latched_and_refuses_to_arm() {
        let (latch, _rx) = StopLatch::new();
        assert!(latch.is_stopped());
        assert!(latch.arm().is_err());
        assert!(!latch.may_move());
    }

    #[test]
    fn trip_sends_every_time_and_keeps_the_first_reason() {
        let (latch, rx) = StopLatch::new();
        latch.clear_confirmed();
        assert!(!latch.is_armed(), "clearing does not arm");
        latch.arm().expect("arm");
        assert!(latch.may_move());
        latch.trip("first");
        latch.trip("second");
        assert_eq!(latch.reason(), "first");
        assert!(!latch.may_move());
        let got: Vec<String> = rx.try_iter().map(|r| r.reason).collect();
        assert_eq!(got, vec!["first", "second"]);
    }

    #[test]
    fn motion_asked_for_before_a_stop_stays_refused_after_it_is_cleared() {
        let (latch, _rx) = StopLatch::new();
        latch.clear_confirmed();
        latch.arm().expect("arm");
        let before = latch.epoch_for_motion();
        assert!(latch.may_move_for(before));
        assert_eq!(latch.with_motion_permit(before, || 1), Some(1));
        latch.trip("operator");
        latch.clear_confirmed();
        latch.arm().expect("arm again");
        assert!(latch.may_move(), "armed again");
        assert!(
            !latch.may_move_for(before),
            "the STOP ended what came before it"
        );
        assert_eq!(latch.with_motion_permit(before, || 1), None);
        let after = latch.epoch_for_motion();
        assert_eq!(latch.with_motion_permit(after, || 2), Some(2));
    }

    #[test]
    fn motion_asked_for_while_stopped_never_moves_after_a_clear() {
        let (latch, _rx) = StopLatch::new();
        let while_stopped = latch.epoch_for_motion();
        latch.clear_confirmed();
        let while_disarmed = latch.epoch_for_motion();
        latch.arm().expect("arm");
        assert!(!latch.may_move_for(while_stopped));
        assert!(!latch.may_move_for(while_disarmed));
        assert!(latch.may_move_for(latch.epoch_for_motion()));
    }
}
