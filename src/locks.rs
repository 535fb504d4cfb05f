//! The one way this crate takes a mutex.
//!
//! A thread that panics while holding a lock poisons it. Every lock here
//! guards plain data that stays valid whatever the holder was doing (a
//! latch flag, a log, a status report), and the STOP path, the run log and
//! the mock must keep working after a panic elsewhere, so a poisoned lock
//! is taken as it is.

use std::sync::{Mutex, MutexGuard};

/// Locks `m`, also when a panicked holder poisoned it.
pub fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}
