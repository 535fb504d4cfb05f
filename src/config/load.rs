//! Reading a config file and turning every failure into one line:
//! `PATH:LINE: key: reason`.

use std::fmt;
use std::path::{Path, PathBuf};

use super::Config;
use super::validate::validate;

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
pub fn load_config(path: &Path) -> Result<Config, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
        path: path.to_path_buf(),
        line: 0,
        key: "file".into(),
        reason: e.to_string().to_lowercase(),
    })?;
    parse_config(&text, path)
}

/// Parses and validates config text; `path` is only used in messages.
pub fn parse_config(text: &str, path: &Path) -> Result<Config, ConfigError> {
    let config: Config = toml::from_str(text).map_err(|e| {
        let offset = e.span().map(|s| s.start).unwrap_or(0);
        let line = line_of_offset(text, offset);
        ConfigError {
            path: path.to_path_buf(),
            line,
            key: key_at_line(text, line),
            reason: reason_with_hint(e.message()),
        }
    })?;
    validate(&config).map_err(|(key, reason)| ConfigError {
        path: path.to_path_buf(),
        line: line_of_key(text, &key),
        key,
        reason,
    })?;
    Ok(config)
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

/// Rewrites serde's "unknown field `x`, expected one of `a`, `b`" into
/// "unknown key `x` (did you mean `a`?)" and lower-cases the rest.
fn reason_with_hint(message: &str) -> String {
    let message = message.trim().lines().next().unwrap_or("").trim();
    let quoted: Vec<&str> = message.split('`').skip(1).step_by(2).collect();
    let is_unknown = message.starts_with("unknown field") || message.starts_with("unknown variant");
    if !is_unknown || quoted.is_empty() {
        return message.to_string();
    }
    let what = if message.starts_with("unknown field") {
        "unknown key"
    } else {
        "unknown value"
    };
    let bad = quoted[0];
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hint_picks_closest_key() {
        let r = reason_with_hint("unknown field `fxx`, expected one of `fx`, `fy`, `width`");
        assert_eq!(r, "unknown key `fxx` (did you mean `fx`?)");
    }

    #[test]
    fn key_line_found_under_table() {
        let text = "[camera]\nwidth = 3\n\n[plant]\nnoise_px = 1\n";
        assert_eq!(line_of_key(text, "plant.noise_px"), 5);
        assert_eq!(line_of_key(text, "plant.seed"), 4);
        assert_eq!(key_at_line(text, 5), "plant.noise_px");
    }
}
