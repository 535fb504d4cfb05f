//! Reading a config file and turning every failure into one line:
//! `PATH:LINE: key: reason`, or `PATH: reason` when the file itself could
//! not be read.

use std::fmt;
use std::path::{Path, PathBuf};

use super::validate::validate;
use super::{Config, MotorDriver};
use crate::textfile::{CONFIG_MAX_BYTES, read_bounded};

/// A config that could not be used, located to a line and a key.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    pub path: PathBuf,
    /// 1-based line; 0 when the file could not be read at all.
    pub line: usize,
    /// Dotted key path such as `camera.fx`, or `file` for I/O errors.
    pub key: String,
    pub reason: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line == 0 {
            // No line and no key to name: the file could not be read.
            return write!(f, "{}: {}", self.path.display(), self.reason);
        }
        write!(
            f,
            "{}:{}: {}: {}",
            self.path.display(),
            self.line,
            self.key,
            self.reason
        )
    }
}

impl std::error::Error for ConfigError {}

/// Reads, parses and validates the config at `path`.
///
/// The read is bounded ([`read_bounded`]): `/dev/zero` or a huge file is
/// refused in one line instead of filling memory or hanging.
pub fn load_config(path: &Path) -> Result<Config, ConfigError> {
    let text = read_bounded(path, CONFIG_MAX_BYTES).map_err(|e| ConfigError {
        path: path.to_path_buf(),
        line: 0,
        key: "file".into(),
        reason: e.to_string(),
    })?;
    parse_config(&text, path)
}

/// An error about `key` of the config file at `path`, located to the line
/// that sets it (for checks made outside this module, such as loading the
/// keymap the config names).
pub fn error_at_key(path: &Path, key: &str, reason: impl Into<String>) -> ConfigError {
    let text = read_bounded(path, CONFIG_MAX_BYTES).unwrap_or_default();
    ConfigError {
        path: path.to_path_buf(),
        line: line_of_key(&text, key),
        key: key.into(),
        reason: reason.into(),
    }
}

/// Parses and validates config text; `path` is only used in messages.
pub fn parse_config(text: &str, path: &Path) -> Result<Config, ConfigError> {
    let mut config: Config = toml::from_str(text).map_err(|e| {
        let offset = e.span().map(|s| s.start).unwrap_or(0);
        let line = line_of_offset(text, offset);
        ConfigError {
            path: path.to_path_buf(),
            line,
            key: key_at_line(text, line),
            reason: reason_with_hint(e.message()),
        }
    })?;
    // The text parsed, so as a plain table too (the checks below read it).
    let root = text.parse::<toml::Table>().unwrap_or_default();
    sections_are_tables(&root).map_err(|key| ConfigError {
        path: path.to_path_buf(),
        line: line_of_key(text, key),
        key: key.into(),
        reason: "must be a table ([section] with key = value lines), not an array".into(),
    })?;
    let sets_zero = root
        .get("motors")
        .and_then(|m| m.get("joint_at_zero"))
        .is_some();
    if config.motors.driver == MotorDriver::Mock && !sets_zero {
        config.zero_motors_at_plant_start();
    }
    validate(&config).map_err(|(key, reason)| ConfigError {
        path: path.to_path_buf(),
        line: line_of_key(text, &key),
        key,
        reason,
    })?;
    Ok(config)
}

/// Every section of the config, as a dotted path.
const SECTIONS: &[&str] = &[
    "camera",
    "plant",
    "plant.target_motion",
    "motors",
    "motors.grbl",
    "detector",
    "servo",
    "safety",
    "record",
    "console",
];

/// serde fills a struct from an array field by field, in declaration
/// order, so `camera = [0, 720]` would silently set `source` and `width`:
/// returns the first section written as an array.
fn sections_are_tables(root: &toml::Table) -> Result<(), &'static str> {
    let section = |dotted: &str| {
        let mut parts = dotted.split('.');
        let first = root.get(parts.next()?)?;
        parts.try_fold(first, |v, p| v.get(p))
    };
    match SECTIONS
        .iter()
        .find(|s| section(s).is_some_and(|v| !v.is_table()))
    {
        Some(bad) => Err(bad),
        None => Ok(()),
    }
}

/// 1-based line number of a byte offset.
fn line_of_offset(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    text.as_bytes()[..end]
        .iter()
        .filter(|b| **b == b'\n')
        .count()
        + 1
}

/// The table a line belongs to and the bare key it assigns, as `table.key`.
///
/// Our config files are plain tables of `key = value` lines, so a backwards
/// scan for the nearest `[table]` header names the key well enough for a
/// one-line error message.
fn key_at_line(text: &str, line: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let here = lines
        .get(line.saturating_sub(1))
        .copied()
        .unwrap_or("")
        .trim();
    let key = here
        .split_once('=')
        .map(|(k, _)| k.trim().trim_matches('"').to_string());
    let header = lines[..line.saturating_sub(1).min(lines.len())]
        .iter()
        .rev()
        .find_map(|l| table_header(l));
    let table = table_header(here).or(header);
    match (table, key) {
        (Some(t), Some(k)) => format!("{t}.{k}"),
        (None, Some(k)) => k,
        (Some(t), None) => t,
        (None, None) => "config".into(),
    }
}

/// `Some("plant.obstacles")` for `[[plant.obstacles]]`, `Some("camera")` for `[camera]`.
fn table_header(line: &str) -> Option<String> {
    let l = line.trim();
    if !l.starts_with('[') {
        return None;
    }
    let inner = l.trim_start_matches('[');
    let end = inner.find(']')?;
    Some(inner[..end].trim().to_string())
}

/// The line on which a dotted key (e.g. `camera.fx`) is set, else the line of
/// its table header, else 1.
fn line_of_key(text: &str, dotted: &str) -> usize {
    let (table, key) = dotted.rsplit_once('.').unwrap_or(("", dotted));
    let mut current = String::new();
    let mut table_line = None;
    for (i, raw) in text.lines().enumerate() {
        if let Some(t) = table_header(raw) {
            current = t;
            if current == table && table_line.is_none() {
                table_line = Some(i + 1);
            }
            continue;
        }
        let assigned = raw.split_once('=').map(|(k, _)| k.trim().trim_matches('"'));
        if current == table && assigned == Some(key) {
            return i + 1;
        }
    }
    table_line.unwrap_or(1)
}

/// Keys that earlier versions had, and what took their place: a config
/// written for one of them gets this instead of a guess at a spelling.
const REPLACED_KEYS: &[(&str, &str)] = &[(
    "abstain_margin",
    "was replaced by `abstain_log_odds` on 2026-12-22 (a margin in log-odds, default 1; see config/default.toml)",
)];

/// Rewrites serde's "unknown field `x`, expected one of `a`, `b`" into
/// "unknown key `x` (did you mean `a`?)" and lower-cases the rest.
fn reason_with_hint(message: &str) -> String {
    let message = message.trim().lines().next().unwrap_or("").trim();
    let quoted: Vec<&str> = message.split('`').skip(1).step_by(2).collect();
    let is_unknown = message.starts_with("unknown field") || message.starts_with("unknown variant");
    if !is_unknown || quoted.is_empty() {
        return in_plain_words(message);
    }
    let what = if message.starts_with("unknown field") {
        "unknown key"
    } else {
        "unknown value"
    };
    let bad = quoted[0];
    let replaced = REPLACED_KEYS.iter().find(|(old, _)| *old == bad);
    if let Some((_, instead)) = replaced.filter(|_| what == "unknown key") {
        return format!("key `{bad}` {instead}");
    }
    let best = quoted[1..]
        .iter()
        .map(|c| (strsim::levenshtein(bad, c), *c))
        .min_by_key(|(d, _)| *d)
        .filter(|(d, c)| *d <= 3.max(c.len() / 3));
    match best {
        Some((_, c)) => format!("{what} `{bad}` (did you mean `{c}`?)"),
        None => {
            let all: Vec<String> = quoted[1..].iter().map(|c| format!("`{c}`")).collect();
            format!("{what} `{bad}` (expected one of {})", all.join(", "))
        }
    }
}

/// What serde and the TOML reader call a type, in an operator's words.
const TYPE_WORDS: &[(&str, &str)] = &[
    ("expected usize", "expected a whole number >= 0"),
    ("expected u64", "expected a whole number >= 0"),
    (
        "expected u32",
        "expected a whole number from 0 to 4294967295",
    ),
    ("expected u16", "expected a whole number from 0 to 65535"),
    ("expected u8", "expected a whole number from 0 to 255"),
    ("expected i64", "expected a whole number"),
    (
        "expected i32",
        "expected a whole number from -2147483648 to 2147483647",
    ),
    ("expected f64", "expected a number"),
    ("expected a sequence", "expected an array"),
    ("floating point `", "number `"),
    ("wanted string or table", "expected a quoted name"),
];

/// Rewrites Rust type names in a parse message (`expected struct
/// CameraConfig`, `expected u32`, `integer `1e20` as i128`) into words.
fn in_plain_words(message: &str) -> String {
    let mut text = message.replace("` as i128", "`");
    if let Some(at) = text.find("expected struct ") {
        let rest = &text[at + "expected struct ".len()..];
        let name_len = rest
            .find(|c: char| !c.is_alphanumeric() && c != '_')
            .unwrap_or(rest.len());
        text = format!("{}expected a table{}", &text[..at], &rest[name_len..]);
    }
    for (rust, words) in TYPE_WORDS {
        text = text.replace(rust, words);
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hint_picks_closest_key() {
        let r = reason_with_hint("unknown field `fxx`, expected one of `fx`, `fy`, `width`");
        assert_eq!(r, "unknown key `fxx` (did you mean `fx`?)");
        let r = reason_with_hint("unknown field `abstain_margin`, expected one of `mu`");
        assert!(
            r.starts_with("key `abstain_margin` was replaced by `abstain_log_odds`"),
            "{r}"
        );
    }

    #[test]
    fn type_names_become_words() {
        assert_eq!(
            in_plain_words("invalid type: integer `5`, expected struct CameraConfig"),
            "invalid type: integer `5`, expected a table"
        );
        assert_eq!(
            in_plain_words("invalid type: integer `99999999999999999999` as i128, expected u64"),
            "invalid type: integer `99999999999999999999`, expected a whole number >= 0"
        );
        assert_eq!(
            in_plain_words("invalid type: floating point `1.5`, expected u32"),
            "invalid type: number `1.5`, expected a whole number from 0 to 4294967295"
        );
    }

    #[test]
    fn key_line_found_under_table() {
        let text = "[camera]\nwidth = 3\n\n[plant]\nnoise_px = 1\n";
        assert_eq!(line_of_key(text, "plant.noise_px"), 5);
        assert_eq!(line_of_key(text, "plant.seed"), 4);
        assert_eq!(key_at_line(text, 5), "plant.noise_px");
    }
}
