//! Standard output that never panics.
//!
//! `print!` panics when a write fails: the reader has gone (`ctrvs sim |
//! head -1`, a pipe closed before the output is read) or the output is a
//! full disk (`> /dev/full`). The commands' reports go through
//! `stdout::out!` and `stdout::outln!` instead. A reader that went away has what it wanted, so the
//! rest of the output is dropped silently and the command ends as it would
//! have (its files written, its motors stopped). Any other write error is
//! said once on standard error, the rest of the output is dropped, and
//! [`failed`] tells `main` to exit with a failure.

use std::io::{ErrorKind, Write};
use std::sync::atomic::{AtomicBool, Ordering};

/// Set by the first failed write: nothing more is written.
static DROPPED: AtomicBool = AtomicBool::new(false);
/// Set when that failure was not a closed pipe.
static FAILED: AtomicBool = AtomicBool::new(false);

/// Writes `args` to standard output (see the module documentation).
pub fn write(args: std::fmt::Arguments) {
    if DROPPED.load(Ordering::Relaxed) {
        return;
    }
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|()| out.flush()) {
        DROPPED.store(true, Ordering::Relaxed);
        if e.kind() != ErrorKind::BrokenPipe {
            FAILED.store(true, Ordering::Relaxed);
            eprintln!("ctrvs: standard output: {e}; the rest of the output is dropped");
        }
    }
}

/// Whether a write to standard output failed other than by a closed pipe.
pub fn failed() -> bool {
    FAILED.load(Ordering::Relaxed)
}

/// `print!` through [`write`]: never panics. Use it as `stdout::out!`.
#[doc(hidden)]
#[macro_export]
macro_rules! __stdout_out {
    ($($arg:tt)*) => {
        $crate::stdout::write(format_args!($($arg)*))
    };
}

/// `println!` through [`write`]: never panics. Use it as
/// `stdout::outln!`.
#[doc(hidden)]
#[macro_export]
macro_rules! __stdout_outln {
    () => {
        $crate::stdout::write(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::stdout::write(format_args!("{}\n", format_args!($($arg)*)))
    };
}

// `#[macro_export]` puts both at the crate root; these names are the ones
// to use.
pub use super::__stdout_out as out;
pub use super::__stdout_outln as outln;
