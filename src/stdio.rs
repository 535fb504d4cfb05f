//! Standard output and error that never panic.
//!
//! `print!` and `eprint!` panic when a write fails: the reader has gone
//! (`ctrvs sim | head -1`, a pipe closed before the output is read), the
//! output is a full disk (`> /dev/full`), or the terminal hung up. The
//! commands' reports go through `stdio::out!` and `stdio::outln!`, their
//! error lines through `stdio::errln!`, instead. A reader that went away
//! has what it wanted, so the rest of the output is dropped silently and
//! the command ends as it would have (its files written, its motors
//! stopped). Any other write error is said once on standard error, the
//! rest of the output is dropped, and [`failed`] tells `main` to exit with
//! a failure.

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
            error_line(format_args!(
                "ctrvs: standard output: {e}; the rest of the output is dropped"
            ));
        }
    }
}

/// Writes `args` and a newline to standard error; a failure is ignored,
/// as there is nowhere left to say it. After a hang-up (SSH dropped, the
/// terminal closed) stderr is a dead pty: the console's last line must not
/// turn how the session ended into a panic.
pub fn error_line(args: std::fmt::Arguments) {
    let _ = writeln!(std::io::stderr(), "{args}");
}

/// Whether standard output has stopped taking writes (its reader went
/// away, or a write failed): a command producing output as it goes may
/// stop there.
pub fn dropped() -> bool {
    DROPPED.load(Ordering::Relaxed)
}

/// Whether a write to standard output failed other than by a closed pipe.
pub fn failed() -> bool {
    FAILED.load(Ordering::Relaxed)
}

/// `print!` through [`write`]: never panics. Use it as `stdio::out!`.
#[doc(hidden)]
#[macro_export]
macro_rules! __stdio_out {
    ($($arg:tt)*) => {
        $crate::stdio::write(format_args!($($arg)*))
    };
}

/// `println!` through [`write`]: never panics. Use it as
/// `stdio::outln!`.
#[doc(hidden)]
#[macro_export]
macro_rules! __stdio_outln {
    () => {
        $crate::stdio::write(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::stdio::write(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// `eprintln!` through [`error_line`]: never panics. Use it as
/// `stdio::errln!`.
#[doc(hidden)]
#[macro_export]
macro_rules! __stdio_errln {
    ($($arg:tt)*) => {
        $crate::stdio::error_line(format_args!($($arg)*))
    };
}

// `#[macro_export]` puts them at the crate root; these names are the ones
// to use.
pub use super::__stdio_errln as errln;
pub use super::__stdio_out as out;
pub use super::__stdio_outln as outln;
