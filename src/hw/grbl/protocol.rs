//! The GRBL 1.1 wire protocol, host side: real-time bytes, line parsing,
//! status reports, and the documented meanings of `error:N` and `ALARM:N`.
//!
//! Everything here is pure (no I/O) so that it can be fuzzed: no input line
//! may make it panic, whatever the bytes (see `tests/it/grbl_parser_props.rs`).

/// Real-time command bytes: GRBL acts on them the moment they arrive, outside
/// the line buffer and the character count.
pub mod realtime {
    /// Status report query.
    pub const STATUS: u8 = b'?';
    /// Feed hold: decelerate to a stop, motion resumable with `~`.
    pub const FEED_HOLD: u8 = b'!';
    /// Cycle start / resume after a feed hold.
    pub const RESUME: u8 = b'~';
    /// Soft reset (ctrl-x): flushes everything; alarms if sent in motion.
    pub const SOFT_RESET: u8 = 0x18;
    /// Jog cancel: decelerate and flush the jog queue; ignored when not jogging.
    pub const JOG_CANCEL: u8 = 0x85;
}

/// GRBL's serial receive buffer (RX_BUFFER_SIZE on the 328p): the host must
/// never have more unacknowledged line bytes than this in flight.
pub const RX_BUFFER_BYTES: usize = 127;

/// GRBL's line buffer (LINE_BUFFER_SIZE); longer lines are rejected with
/// `error:11`, so the host refuses to send them at all.
pub const MAX_LINE_CHARS: usize = 80;

/// Longest line we keep from the controller; anything longer is noise.
pub const MAX_REPLY_CHARS: usize = 256;

/// A machine state as GRBL names it in a status report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GrblState {
    Idle,
    Run,
    /// `Hold:0` = hold complete, `Hold:1` = decelerating.
    Hold(u8),
    Jog,
    Alarm,
    /// `Door:0..3`: safety door states.
    Door(u8),
    Check,
    Home,
    Sleep,
    /// grblHAL tool change: stopped, waiting for the operator.
    Tool,
}

impl GrblState {
    /// Parses `Idle`, `Hold:0`, `Door:1`, ...
    pub fn parse(s: &str) -> Option<Self> {
        let (name, sub) = match s.split_once(':') {
            Some((n, v)) => (n, Some(v.parse::<u8>().ok()?)),
            None => (s, None),
        };
        Some(match (name, sub) {
            ("Idle", None) => Self::Idle,
            ("Run", None) => Self::Run,
            ("Hold", s) => Self::Hold(s.unwrap_or(0)),
            ("Jog", None) => Self::Jog,
            ("Alarm", None) => Self::Alarm,
            ("Door", s) => Self::Door(s.unwrap_or(0)),
            ("Check", None) => Self::Check,
            ("Home", None) => Self::Home,
            ("Sleep", None) => Self::Sleep,
            ("Tool", None) => Self::Tool,
            _ => return None,
        })
    }

    /// Whether the machine may still be moving.
    pub fn in_motion(self) -> bool {
        matches!(self, Self::Run | Self::Jog | Self::Home | Self::Hold(1))
    }
}

/// One `<...>` status report, fields parsed by key (their order and presence
/// vary with `$10` and with what changed since the last report).
#[derive(Debug, Clone, PartialEq)]
pub struct StatusReport {
    pub state: GrblState,
    /// Machine position, when reported.
    pub mpos: Option<[f64; 3]>,
    /// Work position, when reported instead of `MPos` (`$10` bit 0 clear).
    pub wpos: Option<[f64; 3]>,
    /// Work coordinate offset; GRBL sends it only now and then.
    pub wco: Option<[f64; 3]>,
    /// Planner blocks and RX bytes free (`Bf:`), when enabled in `$10`.
    pub buffer: Option<(u32, u32)>,
    /// Input pins that are active (`Pn:XYZPDHRS`).
    pub pins: Option<String>,
    /// The raw report, without `<` `>`, for display and logs.
    pub raw: String,
}

impl StatusReport {
    /// Machine position, from `MPos` or from `WPos + WCO` (using `wco` when
    /// this report has no offset of its own).
    pub fn machine_position(&self, last_wco: Option<[f64; 3]>) -> Option<[f64; 3]> {
        if let Some(m) = self.mpos {
            return Some(m);
        }
        let w = self.wpos?;
        let o = self.wco.or(last_wco)?;
        Some([w[0] + o[0], w[1] + o[1], w[2] + o[2]])
    }
}

/// One line from the controller, classified.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    /// `ok`: the oldest pending line was accepted.
    Ok,
    /// `error:N`: the oldest pending line was rejected.
    Error(u8),
    /// `ALARM:N` (push message).
    Alarm(u8),
    /// `Grbl 1.1h ['$' for help]`: the controller (re)started; every pending
    /// line is gone.
    Banner(String),
    /// `<...>` status report (push message).
    Status(StatusReport),
    /// `[MSG:...]`, `[VER:...]`, `[OPT:...]`, `[GC:...]`, ... (push message).
    Feedback(String),
    /// `$N=value` from `$$`.
    Setting(u16, f64),
    /// `>G54:ok` startup-line echo and anything else printable we do not use.
    Other(String),
    /// An empty line (GRBL ends lines with `\r\n`).
    Empty,
    /// Not something GRBL 1.1 sends: wrong baud rate, noise, another device.
    Garbage(String),
}

impl Reply {
    /// Whether this reply acknowledges a pending line (and so frees its
    /// bytes in the character count).
    pub fn is_ack(&self) -> bool {
        matches!(self, Reply::Ok | Reply::Error(_))
    }
}

/// Classifies one line (without its line ending). Never panics.
pub fn parse_line(bytes: &[u8]) -> Reply {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return Reply::Garbage(String::from_utf8_lossy(bytes).into_owned());
    };
    let line = text.trim_matches(|c: char| c == '\r' || c == '\n' || c == ' ');
    if line.is_empty() {
        return Reply::Empty;
    }
    if line.len() > MAX_REPLY_CHARS || line.chars().any(|c| c.is_control() || !c.is_ascii()) {
        return Reply::Garbage(line.chars().take(64).collect());
    }
    if line == "ok" {
        return Reply::Ok;
    }
    if let Some(n) = line.strip_prefix("error:") {
        return n
            .parse()
            .map(Reply::Error)
            .unwrap_or_else(|_| Reply::Garbage(line.into()));
    }
    if let Some(n) = line.strip_prefix("ALARM:") {
        return n
            .parse()
            .map(Reply::Alarm)
            .unwrap_or_else(|_| Reply::Garbage(line.into()));
    }
    if line.starts_with("Grbl ") || line.starts_with("GrblHAL ") {
        return Reply::Banner(line.into());
    }
    if let Some(inner) = line.strip_prefix('<').and_then(|l| l.strip_suffix('>')) {
        return parse_status(inner)
            .map(Reply::Status)
            .unwrap_or_else(|| Reply::Garbage(line.into()));
    }
    if line.starts_with('[') && line.ends_with(']') {
        return Reply::Feedback(line.into());
    }
    if let Some(setting) = line.strip_prefix('$')
        && let Some((n, v)) = setting.split_once('=')
    {
        // `$110=nan` is kept as a setting (not garbage), so that the
        // connect-time check refuses it by name.
        return match (n.parse(), v.trim().parse::<f64>()) {
            (Ok(n), Ok(v)) => Reply::Setting(n, v),
            _ => Reply::Garbage(line.into()),
        };
    }
    if line.starts_with('>') {
        return Reply::Other(line.into());
    }
    Reply::Garbage(line.into())
}

fn parse_axes(s: &str) -> Option<[f64; 3]> {
    // GRBL may report more than three axes (grblHAL A/B/C); we use XYZ.
    let mut it = s.split(',').map(|v| v.trim().parse::<f64>());
    let mut out = [0.0; 3];
    for slot in &mut out {
        let v = it.next()?.ok()?;
        if !v.is_finite() {
            return None;
        }
        *slot = v;
    }
    Some(out)
}

/// Parses the inside of `<...>`: the state first, then `Key:value` fields in
/// any order. Unknown fields are ignored; a malformed known field rejects the
/// whole report (a half-read position is worse than none).
pub fn parse_status(inner: &str) -> Option<StatusReport> {
    let mut fields = inner.split('|');
    let state = GrblState::parse(fields.next()?)?;
    let mut r = StatusReport {
        state,
        mpos: None,
        wpos: None,
        wco: None,
        buffer: None,
        pins: None,
        raw: inner.to_string(),
    };
    for f in fields {
        let (key, value) = f.split_once(':').unwrap_or((f, ""));
        match key {
            "MPos" => r.mpos = Some(parse_axes(value)?),
            "WPos" => r.wpos = Some(parse_axes(value)?),
            "WCO" => r.wco = Some(parse_axes(value)?),
            "Bf" => {
                let (a, b) = value.split_once(',')?;
                r.buffer = Some((a.trim().parse().ok()?, b.trim().parse().ok()?));
            }
            "Pn" => r.pins = Some(value.to_string()),
            // Ln, F, FS, Ov, A and grblHAL extras: not needed here.
            _ => {}
        }
    }
    Some(r)
}

/// What `error:N` means (GRBL 1.1 `error_codes_en_US.csv`).
pub fn error_meaning(code: u8) -> &'static str {
    match code {
        1 => "G-code words consist of a letter and a value; letter was not found",
        2 => "numeric value format is not valid or missing an expected value",
        3 => "'$' system command was not recognized or supported",
        4 => "negative value received for an expected positive value",
        5 => "homing cycle is not enabled via settings",
        6 => "minimum step pulse time must be greater than 3 usec",
        7 => "EEPROM read failed; reset and restored to default values",
        8 => "'$' command cannot be used unless Grbl is IDLE",
        9 => "G-code locked out during alarm or jog state",
        10 => "soft limits cannot be enabled without homing also enabled",
        11 => "max characters per line exceeded; line was not processed",
        12 => "'$' setting value exceeds the maximum step rate supported",
        13 => "safety door detected as opened and door state initiated",
        14 => "build info or startup line exceeded EEPROM line length limit",
        15 => "jog target exceeds machine travel; command ignored",
        16 => "jog command with no '=' or contains prohibited g-code",
        17 => "laser mode requires PWM output",
        20 => "unsupported or invalid g-code command found in block",
        21 => "more than one g-code command from same modal group found in block",
        22 => "feed rate has not yet been set or is undefined",
        23 => "g-code command in block requires an integer value",
        24 => "two g-code commands that both require the use of the XYZ axis words were detected",
        25 => "a g-code word was repeated in the block",
        26 => "a g-code command requires XYZ axis words in the block, but none were detected",
        27 => "N line number value is not within the valid range of 1 - 9,999,999",
        28 => "a g-code command is missing some required P or L value words",
        29 => "only work coordinate systems G54-G59 are supported",
        30 => "G53 requires either a G0 seek or G1 feed motion mode to be active",
        31 => "unused axis words in the block and G80 motion mode cancel is active",
        32 => "a G2 or G3 arc has no XYZ axis words in the selected plane",
        33 => "the motion command has an invalid target",
        34 => "arc radius definition: mathematical error computing the arc geometry",
        35 => "arc offset definition: missing the IJK offset word in the selected plane",
        36 => "unused, leftover g-code words that aren't used by any command in the block",
        37 => {
            "G43.1 dynamic tool length offset cannot apply to an axis other than its configured axis"
        }
        38 => "tool number greater than max supported value",
        _ => "unknown error code (not in the GRBL 1.1 table)",
    }
}

/// What `ALARM:N` means (GRBL 1.1 `alarm_codes_en_US.csv`).
pub fn alarm_meaning(code: u8) -> &'static str {
    match code {
        1 => {
            "hard limit triggered; machine position is likely lost, re-homing is highly recommended"
        }
        2 => "motion target exceeds machine travel (soft limit); machine position safely retained",
        3 => "reset while in motion; position cannot be guaranteed, lost steps are likely",
        4 => "probe fail: probe not in the expected initial state before the probe cycle",
        5 => "probe fail: probe did not contact the workpiece within the programmed travel",
        6 => "homing fail: reset during active homing cycle",
        7 => "homing fail: safety door was opened during active homing cycle",
        8 => "homing fail: cycle failed to clear limit switch when pulling off",
        9 => "homing fail: could not find limit switch within search distance",
        10 => "homing fail: could not find the second limit switch for self-squaring",
        _ => "unknown alarm code (not in the GRBL 1.1 table)",
    }
}

/// Whether an alarm means the machine position can no longer be trusted.
pub fn alarm_loses_position(code: u8) -> bool {
    matches!(code, 1 | 3 | 6..=10)
}

/// `error:N (meaning)`, one line.
pub fn describe_error(code: u8) -> String {
    format!("error:{code} ({})", error_meaning(code))
}

/// `ALARM:N (meaning)`, one line.
pub fn describe_alarm(code: u8) -> String {
    format!("ALARM:{code} ({})", alarm_meaning(code))
}

/// The smallest increment a jog line carries, in GRBL units: [`jog_line`]
/// writes 4 decimals, so a remainder under half of this cannot be sent.
pub const JOG_RESOLUTION: f64 = 1e-4;

/// Formats a relative jog in GRBL units (X mm, Y mm, Z the q3 unit) at feed
/// `feed` units/min, to [`JOG_RESOLUTION`]. Zero axes are left out; `None`
/// if nothing would move or a value is not finite.
pub fn jog_line(delta: [f64; 3], feed: f64) -> Option<String> {
    if !feed.is_finite() || feed <= 0.0 || delta.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mut line = String::from("$J=G91 G21");
    let mut any = false;
    for (axis, v) in ["X", "Y", "Z"].iter().zip(delta) {
        let text = format!("{v:.4}");
        if text
            .trim_start_matches('-')
            .trim_start_matches(['0', '.'])
            .is_empty()
        {
            continue;
        }
        line.push(' ');
        line.push_str(axis);
        line.push_str(&text);
        any = true;
    }
    if !any {
        return None;
    }
    // Never `F0.0` (GRBL rejects a zero feed): tiny moves get 0.1 units/min.
    line.push_str(&format!(" F{:.1}", feed.max(0.1)));
    (line.len() < MAX_LINE_CHARS).then_some(line)
}

/// Parses the numbers back out of a jog line (what the fake peer and the
/// driver agree was commanded).
pub fn jog_axes(line: &str) -> Option<([f64; 3], f64)> {
    let body = line.strip_prefix("$J=")?;
    let mut d = [0.0; 3];
    let mut feed = None;
    for word in body.split_whitespace() {
        let (letter, value) = word.split_at_checked(1)?;
        let v = || value.parse::<f64>().ok().filter(|v| v.is_finite());
        match letter {
            "X" => d[0] = v()?,
            "Y" => d[1] = v()?,
            "Z" => d[2] = v()?,
            "F" => feed = Some(v()?),
            "G" => {}
            _ => return None,
        }
    }
    Some((d, feed?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_fields_in_any_order() {
        let a =
            parse_line(b"<Jog|MPos:1.000,2.500,-0.100|Bf:15,127|FS:500,0|WCO:0.000,0.000,0.000>");
        let b = parse_line(b"<Jog|FS:500,0|Ov:100,100,100|MPos:1.000,2.500,-0.100>");
        for r in [a, b] {
            let Reply::Status(s) = r else {
                panic!("not a status: {r:?}")
            };
            assert_eq!(s.state, GrblState::Jog);
            assert_eq!(s.mpos, Some([1.0, 2.5, -0.1]));
        }
    }

    #[test]
    fn wpos_plus_wco_gives_machine_position() {
        let Reply::Status(s) = parse_line(b"<Idle|WPos:1.0,1.0,1.0|FS:0,0>") else {
            panic!()
        };
        assert_eq!(s.machine_position(None), None);
        assert_eq!(
            s.machine_position(Some([1.0, 2.0, 3.0])),
            Some([2.0, 3.0, 4.0])
        );
    }

    #[test]
    fn classifies_the_documented_lines() {
        assert_eq!(parse_line(b"ok\r"), Reply::Ok);
        assert_eq!(parse_line(b"error:9"), Reply::Error(9));
        assert_eq!(parse_line(b"ALARM:3"), Reply::Alarm(3));
        assert!(matches!(
            parse_line(b"Grbl 1.1h ['$' for help]"),
            Reply::Banner(_)
        ));
        assert!(matches!(
            parse_line(b"[MSG:'$H'|'$X' to unlock]"),
            Reply::Feedback(_)
        ));
        assert_eq!(parse_line(b"$100=80.000"), Reply::Setting(100, 80.0));
        assert!(matches!(parse_line(b"\xff\xfe ok"), Reply::Garbage(_)));
        assert!(matches!(
            parse_line(b"<Bogus|MPos:0,0,0>"),
            Reply::Garbage(_)
        ));
        assert!(matches!(
            parse_line(b"<Idle|MPos:0,nan,0>"),
            Reply::Garbage(_)
        ));
    }

    #[test]
    fn jog_line_round_trips_and_skips_zero_axes() {
        let line = jog_line([1.25, 0.0, -0.0312], 600.0).unwrap_or_default();
        assert_eq!(line, "$J=G91 G21 X1.2500 Z-0.0312 F600.0");
        assert_eq!(jog_axes(&line), Some(([1.25, 0.0, -0.0312], 600.0)));
        assert_eq!(jog_line([0.0, 0.00001, 0.0], 100.0), None);
        assert_eq!(jog_line([1.0, 0.0, 0.0], f64::NAN), None);
    }
}
