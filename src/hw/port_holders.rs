//! Which processes hold a serial port's lock, so that a stop from outside
//! can reach the motors while another process has them.
//!
//! Why: a port is opened exclusively (serialport takes an `flock` on the
//! device and sets `TIOCEXCL`), so while the console or `ctrvs hw jog` runs,
//! `ctrvs-stop` and `ctrvs hw stop` cannot open it. That is exactly when a
//! foot pedal or an operator in a second SSH session needs them (until
//! 2026-12-24 they failed there with "Unable to acquire exclusive lock").
//! The holder is read from the kernel's table of file locks
//! (`/proc/locks`, Linux), which needs no cooperation from it: a hung
//! console is found too. Processes that merely have the device open (socat
//! keeps its own pty's far end open) do not keep anyone out and are not
//! listed.

use std::os::unix::fs::MetadataExt;
use std::time::{Duration, Instant};

/// A process that holds the port's lock.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PortHolder {
    pub pid: u32,
    /// The process's command name (`/proc/PID/comm`, at most 15 bytes).
    pub name: String,
}

impl PortHolder {
    /// The console or `ctrvs hw ...`: a process that stops its motors on
    /// SIGTERM before it exits (`ctrvs-stop` is another name: it is
    /// stopping them already, and is left alone).
    pub fn stops_on_sigterm(&self) -> bool {
        self.name == "ctrvs"
    }
}

impl std::fmt::Display for PortHolder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} (pid {})", self.name, self.pid)
    }
}

/// The processes other than this one that hold an `flock` on `port` (a
/// symlink such as a socat link is followed to its device), by pid. Empty
/// where `/proc/locks` does not exist.
pub fn holders_of(port: &str) -> Vec<PortHolder> {
    let (Ok(device), Ok(table)) = (
        std::fs::metadata(port),
        std::fs::read_to_string("/proc/locks"),
    ) else {
        return Vec::new();
    };
    let me = std::process::id();
    let mut pids: Vec<u32> = table
        .lines()
        .filter_map(|line| flock_holder(line, device.dev(), device.ino()))
        .filter(|&pid| pid != me)
        .collect();
    pids.sort_unstable();
    pids.dedup();
    pids.into_iter()
        .map(|pid| PortHolder {
            pid,
            name: command_name(pid),
        })
        .collect()
}

/// The pid in one `/proc/locks` line when it is a granted `FLOCK` on the
/// file `(dev, ino)`. The kernel writes `ID: FLOCK ADVISORY WRITE PID
/// MAJ:MIN:INODE START END`, major and minor in hex; a request still
/// waiting has `->` after the id and holds nothing.
fn flock_holder(line: &str, dev: u64, ino: u64) -> Option<u32> {
    let fields: Vec<&str> = line.split_whitespace().collect();
    let [_, "FLOCK", _, _, pid, file, ..] = fields.as_slice() else {
        return None;
    };
    let mut parts = file.split(':');
    let major = u64::from_str_radix(parts.next()?, 16).ok()?;
    let minor = u64::from_str_radix(parts.next()?, 16).ok()?;
    let inode: u64 = parts.next()?.parse().ok()?;
    let (dev_major, dev_minor) = split_dev(dev);
    (major == dev_major && minor == dev_minor && inode == ino)
        .then(|| pid.parse().ok())
        .flatten()
}

/// A Linux `dev_t` as (major, minor): glibc's encoding, 12 + 20 bits of
/// major and 8 + 24 of minor, interleaved.
fn split_dev(dev: u64) -> (u64, u64) {
    let major = ((dev >> 8) & 0xfff) | ((dev >> 32) & 0xffff_f000);
    let minor = (dev & 0xff) | ((dev >> 12) & 0xffff_ff00);
    (major, minor)
}

fn command_name(pid: u32) -> String {
    std::fs::read_to_string(format!("/proc/{pid}/comm"))
        .map(|s| s.trim_end().to_owned())
        .unwrap_or_else(|_| "?".into())
}

/// The holders of `port` as one clause for an error message, e.g.
/// "held by ctrvs (pid 4242); `ctrvs-stop` stops its motors and ends it",
/// or `None` when none is found.
pub fn describe_holders(port: &str) -> Option<String> {
    let holders = holders_of(port);
    if holders.is_empty() {
        return None;
    }
    let hint = if holders.iter().any(PortHolder::stops_on_sigterm) {
        "; `ctrvs-stop` stops its motors and ends it"
    } else {
        ""
    };
    Some(format!("{}{hint}", describe(&holders)))
}

/// How long a ctrvs process sent SIGTERM may take to stop its motors and
/// exit before it is killed. On grbl-sim a console that was jogging ends
/// 0.1 s after SIGTERM (2026-12-24); one still there after 2 s is hung,
/// and its motors must be stopped without it.
pub const HOLDER_EXIT_WAIT: Duration = Duration::from_secs(2);

/// How long the port may stay held after a SIGKILL (the kernel closes a
/// killed process's descriptors at once; this only bounds the wait).
const KILLED_EXIT_WAIT: Duration = Duration::from_secs(1);

/// Frees `port` for a STOP: every ctrvs process holding it gets SIGTERM,
/// which stops its motors and ends it, and SIGKILL if it has not ended
/// after `wait`; a `ctrvs-stop` holding it is waited for. `say` gets one
/// line per step, for the operator. `Ok(false)`: nobody holds the port (the
/// reason it could not be opened is elsewhere); `Ok(true)`: the port is
/// free now; `Err`: it stays held (by another program, or another user's
/// process this one may not signal), with why.
pub fn end_holders(
    port: &str,
    wait: Duration,
    say: &mut dyn FnMut(String),
) -> Result<bool, String> {
    use nix::sys::signal::{Signal, kill};
    use nix::unistd::Pid;

    let holders = holders_of(port);
    if holders.is_empty() {
        return Ok(false);
    }
    let send = |h: &PortHolder, signal: Signal| {
        let pid = i32::try_from(h.pid).map_err(|_| format!("pid {} out of range", h.pid))?;
        kill(Pid::from_raw(pid), signal).map_err(|e| format!("cannot signal {h}: {e}"))
    };
    let ours: Vec<&PortHolder> = holders.iter().filter(|h| h.stops_on_sigterm()).collect();
    let stopping = holders
        .iter()
        .all(|h| h.stops_on_sigterm() || h.name == "ctrvs-stop");
    if !stopping {
        return Err(format!("{port} is {}", describe(&holders)));
    }
    for h in &ours {
        send(h, Signal::SIGTERM)?;
        say(format!(
            "{port} is held by {h}: sent SIGTERM, which stops its motors and ends it"
        ));
    }
    let started = Instant::now();
    if wait_until_free(port, wait) {
        say(format!(
            "{port} is free after {:.2} s",
            started.elapsed().as_secs_f64()
        ));
        return Ok(true);
    }
    for h in holders_of(port).iter().filter(|h| h.stops_on_sigterm()) {
        send(h, Signal::SIGKILL)?;
        say(format!(
            "{h} did not end within {:.1} s: killed (its terminal may need `reset`)",
            wait.as_secs_f64()
        ));
    }
    if wait_until_free(port, KILLED_EXIT_WAIT) {
        return Ok(true);
    }
    Err(format!("{port} is still {}", describe(&holders_of(port))))
}

/// Polls until nobody holds `port`, at most `wait`; whether it is free.
fn wait_until_free(port: &str, wait: Duration) -> bool {
    let deadline = Instant::now() + wait;
    loop {
        if holders_of(port).is_empty() {
            return true;
        }
        if Instant::now() >= deadline {
            return false;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn describe(holders: &[PortHolder]) -> String {
    let names: Vec<String> = holders.iter().map(ToString::to_string).collect();
    format!("held by {}", names.join(", "))
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;
    use std::process::Command;

    /// `flock(1)` (util-linux) takes the same lock as serialport's open;
    /// `-o` keeps it from its `sleep`, so that killing flock frees it.
    fn hold_with_flock(path: &std::path::Path) -> std::process::Child {
        let child = Command::new("flock")
            .arg("-o")
            .arg(path)
            .args(["sleep", "30"])
            .spawn()
            .unwrap_or_else(|e| panic!("flock(1): {e}"));
        let end = Instant::now() + Duration::from_secs(5);
        while holders_of(&path.to_string_lossy()).is_empty() {
            assert!(Instant::now() < end, "flock(1) never took the lock");
            std::thread::sleep(Duration::from_millis(5));
        }
        child
    }

    #[test]
    fn the_process_holding_the_lock_is_found_by_pid_and_name_also_through_a_symlink() {
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let file = dir.path().join("port");
        std::fs::write(&file, b"").unwrap_or_else(|e| panic!("{e}"));
        let link = dir.path().join("link");
        std::os::unix::fs::symlink(&file, &link).unwrap_or_else(|e| panic!("{e}"));
        let path = file.to_string_lossy().into_owned();
        // Open is not held: nobody keeps anyone out.
        let _open_here = std::fs::File::open(&file).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(holders_of(&path), Vec::new());

        let mut child = hold_with_flock(&file);
        let direct = holders_of(&path);
        let through_link = holders_of(&link.to_string_lossy());
        let described = describe_holders(&path);
        let _ = child.kill();
        let _ = child.wait();
        // flock(1) runs `sleep` as its child; the lock's owner is flock.
        assert_eq!(direct.len(), 1, "{direct:?}");
        assert_eq!(direct[0].pid, child.id());
        assert_eq!(direct[0].name, "flock");
        assert_eq!(through_link, direct);
        assert!(!direct[0].stops_on_sigterm());
        assert_eq!(
            described,
            Some(format!("held by flock (pid {})", child.id())),
            "no hint to use ctrvs-stop on another program"
        );
        let end = Instant::now() + Duration::from_secs(5);
        while !holders_of(&path).is_empty() {
            assert!(Instant::now() < end, "the lock outlived its holder");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    #[test]
    fn a_lock_line_is_read_only_when_it_is_a_granted_flock_on_that_file() {
        let dev = 27; // 00:1b
        assert_eq!(
            flock_holder("1: FLOCK  ADVISORY  WRITE 11812 00:1b:3 0 EOF", dev, 3),
            Some(11812)
        );
        for other in [
            "1: FLOCK  ADVISORY  WRITE 11812 00:1b:4 0 EOF",
            "1: FLOCK  ADVISORY  WRITE 11812 00:1c:3 0 EOF",
            "1: -> FLOCK  ADVISORY  WRITE 11813 00:1b:3 0 EOF",
            "2: POSIX  ADVISORY  WRITE 900 00:1b:3 0 EOF",
            "3: OFDLCK ADVISORY  READ  -1 00:1b:3 0 EOF",
            "garbage",
            "",
        ] {
            assert_eq!(flock_holder(other, dev, 3), None, "{other}");
        }
    }

    #[test]
    fn device_numbers_split_as_the_kernel_writes_them() {
        // /dev/null is 1:3 on every Linux.
        let null = std::fs::metadata("/dev/null").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            split_dev(std::os::unix::fs::MetadataExt::rdev(&null)),
            (1, 3)
        );
        // makedev(3)'s layout for numbers past 12 bits of major and 8 of minor.
        let makedev = |major: u64, minor: u64| {
            (minor & 0xff)
                | ((major & 0xfff) << 8)
                | ((minor & 0xffff_ff00) << 12)
                | ((major & 0xffff_f000) << 32)
        };
        for (major, minor) in [(0, 27), (259, 65_537), (4_095, 255), (4_096, 1 << 20)] {
            assert_eq!(split_dev(makedev(major, minor)), (major, minor));
        }
    }

    #[test]
    fn a_port_that_does_not_exist_has_no_holder() {
        assert_eq!(holders_of("/dev/ctrvs-no-such-port"), Vec::new());
        assert_eq!(describe_holders("/dev/ctrvs-no-such-port"), None);
    }
}
