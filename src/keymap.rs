//! Keymaps: TOML files of `{ key, action, desc }` entries per mode scope,
//! parsed into [`Action`]s.
//!
//! The console's help popup and status-bar hints are generated from the live
//! [`Keymap`], so they cannot drift from what the keys really do. Loading
//! rejects what would make the console unsafe or confusing: a duplicate
//! binding in one scope, a mode binding that shadows a global one, and a
//! keymap without a STOP key.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use serde::{Deserialize, Serialize};

/// The shipped default keymap.
pub const DEFAULT_KEYMAP: &str = include_str!("../keymaps/default.toml");
/// The shipped vim-flavoured keymap (merged over the default).
pub const VIM_KEYMAP: &str = include_str!("../keymaps/vim.toml");

/// Everything a key can ask the console to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    /// STOP all motion; latches. Read before modes, popups and the keymap scopes.
    Stop,
    /// Ask to clear the STOP latch (needs `confirm`); only permits arming again.
    ResetStop,
    /// Answer yes to the open question (reset stop, quit while armed).
    Confirm,
    /// Answer no / close a popup / leave JOG, DONE or FAILED for IDLE.
    Cancel,
    Arm,
    Disarm,
    JogQ1Plus,
    JogQ1Minus,
    JogQ2Plus,
    JogQ2Minus,
    JogQ3Plus,
    JogQ3Minus,
    /// Switch jogging between the fine and the coarse step.
    JogStepToggle,
    /// Run the Jacobian initialisation (Eq. 7).
    InitJacobian,
    /// Start servoing, or pause it when running.
    ServoToggle,
    CycleLaw,
    TargetUp,
    TargetDown,
    TargetLeft,
    TargetRight,
    TargetCenter,
    ToggleCamera,
    FreezeDisplay,
    RecordToggle,
    Help,
    Quit,
    /// Unbinds a default key in a user keymap.
    None,
}

impl Action {
    /// Every action a keymap may bind (all but `None`), in help order.
    pub const ALL: [Action; 26] = [
        Action::Stop,
        Action::ResetStop,
        Action::Confirm,
        Action::Cancel,
        Action::Arm,
        Action::Disarm,
        Action::JogQ1Plus,
        Action::JogQ1Minus,
        Action::JogQ2Plus,
        Action::JogQ2Minus,
        Action::JogQ3Plus,
        Action::JogQ3Minus,
        Action::JogStepToggle,
        Action::InitJacobian,
        Action::ServoToggle,
        Action::CycleLaw,
        Action::TargetUp,
        Action::TargetDown,
        Action::TargetLeft,
        Action::TargetRight,
        Action::TargetCenter,
        Action::ToggleCamera,
        Action::FreezeDisplay,
        Action::RecordToggle,
        Action::Help,
        Action::Quit,
    ];

    /// The name used in keymap files.
    pub fn name(self) -> String {
        serde_json::to_value(self)
            .ok()
            .and_then(|v| v.as_str().map(str::to_owned))
            .unwrap_or_default()
    }
}

/// Where a binding applies: everywhere, or in one mode only.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scope {
    Global,
    Stopped,
    Disarmed,
    Idle,
    Jog,
    Init,
    Servo,
    Done,
    Failed,
}

impl Scope {
    pub const ALL: [Scope; 9] = [
        Scope::Global,
        Scope::Stopped,
        Scope::Disarmed,
        Scope::Idle,
        Scope::Jog,
        Scope::Init,
        Scope::Servo,
        Scope::Done,
        Scope::Failed,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Scope::Global => "global",
            Scope::Stopped => "stopped",
            Scope::Disarmed => "disarmed",
            Scope::Idle => "idle",
            Scope::Jog => "jog",
            Scope::Init => "init",
            Scope::Servo => "servo",
            Scope::Done => "done",
            Scope::Failed => "failed",
        }
    }
}

/// A key with modifiers, as written in keymap files ("space", "q", "?",
/// "shift+up", "ctrl+c", "f1").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Key {
    code: KeyName,
    ctrl: bool,
    alt: bool,
    shift: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
enum KeyName {
    Char(char),
    Up,
    Down,
    Left,
    Right,
    Enter,
    Esc,
    Tab,
    Backspace,
    Home,
    End,
    PageUp,
    PageDown,
    F(u8),
}

impl Key {
    /// Parses "ctrl+shift+up", "space", "Q", "?" ...
    pub fn parse(text: &str) -> Result<Key, String> {
        let mut ctrl = false;
        let mut alt = false;
        let mut shift = false;
        let parts: Vec<&str> = if text == "+" {
            vec!["+"]
        } else {
            text.split('+').collect()
        };
        let Some((last, mods)) = parts.split_last() else {
            return Err("empty key".into());
        };
        for m in mods {
            match m.to_ascii_lowercase().as_str() {
                "ctrl" | "control" => ctrl = true,
                "alt" | "meta" => alt = true,
                "shift" => shift = true,
                other => return Err(format!("unknown modifier {other:?} in key {text:?}")),
            }
        }
        let lower = last.to_ascii_lowercase();
        let code = match lower.as_str() {
            "space" => KeyName::Char(' '),
            "up" => KeyName::Up,
            "down" => KeyName::Down,
            "left" => KeyName::Left,
            "right" => KeyName::Right,
            "enter" | "return" => KeyName::Enter,
            "esc" | "escape" => KeyName::Esc,
            "tab" => KeyName::Tab,
            "backspace" => KeyName::Backspace,
            "home" => KeyName::Home,
            "end" => KeyName::End,
            "pageup" => KeyName::PageUp,
            "pagedown" => KeyName::PageDown,
            _ => {
                let mut chars = last.chars();
                match (chars.next(), chars.next()) {
                    (Some(c), None) => {
                        if c.is_ascii_uppercase() {
                            shift = true;
                        }
                        KeyName::Char(c)
                    }
                    _ => match lower.strip_prefix('f').and_then(|n| n.parse::<u8>().ok()) {
                        Some(n) if (1..=12).contains(&n) => KeyName::F(n),
                        _ => return Err(format!("unknown key {text:?}")),
                    },
                }
            }
        };
        Ok(Key {
            code,
            ctrl,
            alt,
            shift,
        })
    }

    /// The key a terminal event stands for, if it is one we can bind.
    pub fn from_event(ev: &KeyEvent) -> Option<Key> {
        let code = match ev.code {
            KeyCode::Char(c) => KeyName::Char(c),
            KeyCode::Up => KeyName::Up,
            KeyCode::Down => KeyName::Down,
            KeyCode::Left => KeyName::Left,
            KeyCode::Right => KeyName::Right,
            KeyCode::Enter => KeyName::Enter,
            KeyCode::Esc => KeyName::Esc,
            KeyCode::Tab => KeyName::Tab,
            KeyCode::Backspace => KeyName::Backspace,
            KeyCode::Home => KeyName::Home,
            KeyCode::End => KeyName::End,
            KeyCode::PageUp => KeyName::PageUp,
            KeyCode::PageDown => KeyName::PageDown,
            KeyCode::F(n) => KeyName::F(n),
            _ => return None,
        };
        let m = ev.modifiers;
        // Terminals report shifted characters as the character itself, with
        // or without SHIFT; the character is what counts.
        let shift = match code {
            KeyName::Char(c) => c.is_ascii_uppercase(),
            _ => m.contains(KeyModifiers::SHIFT),
        };
        Some(Key {
            code,
            ctrl: m.contains(KeyModifiers::CONTROL),
            alt: m.contains(KeyModifiers::ALT),
            shift,
        })
    }

    /// The crossterm event for this key (tests inject these).
    pub fn to_event(self) -> KeyEvent {
        let code = match self.code {
            KeyName::Char(c) => KeyCode::Char(c),
            KeyName::Up => KeyCode::Up,
            KeyName::Down => KeyCode::Down,
            KeyName::Left => KeyCode::Left,
            KeyName::Right => KeyCode::Right,
            KeyName::Enter => KeyCode::Enter,
            KeyName::Esc => KeyCode::Esc,
            KeyName::Tab => KeyCode::Tab,
            KeyName::Backspace => KeyCode::Backspace,
            KeyName::Home => KeyCode::Home,
            KeyName::End => KeyCode::End,
            KeyName::PageUp => KeyCode::PageUp,
            KeyName::PageDown => KeyCode::PageDown,
            KeyName::F(n) => KeyCode::F(n),
        };
        let mut m = KeyModifiers::NONE;
        if self.ctrl {
            m |= KeyModifiers::CONTROL;
        }
        if self.alt {
            m |= KeyModifiers::ALT;
        }
        if self.shift {
            m |= KeyModifiers::SHIFT;
        }
        KeyEvent::new(code, m)
    }
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.ctrl {
            f.write_str("ctrl+")?;
        }
        if self.alt {
            f.write_str("alt+")?;
        }
        let is_char = matches!(self.code, KeyName::Char(_));
        if self.shift && !is_char {
            f.write_str("shift+")?;
        }
        match self.code {
            KeyName::Char(' ') => f.write_str("space"),
            KeyName::Char(c) => write!(f, "{c}"),
            KeyName::Up => f.write_str("up"),
            KeyName::Down => f.write_str("down"),
            KeyName::Left => f.write_str("left"),
            KeyName::Right => f.write_str("right"),
            KeyName::Enter => f.write_str("enter"),
            KeyName::Esc => f.write_str("esc"),
            KeyName::Tab => f.write_str("tab"),
            KeyName::Backspace => f.write_str("backspace"),
            KeyName::Home => f.write_str("home"),
            KeyName::End => f.write_str("end"),
            KeyName::PageUp => f.write_str("pageup"),
            KeyName::PageDown => f.write_str("pagedown"),
            KeyName::F(n) => write!(f, "f{n}"),
        }
    }
}

/// Why a keymap was rejected; `Display` is the one line an operator sees.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KeymapError {
    #[error("{source_name}: {message}")]
    Parse {
        source_name: String,
        message: String,
    },
    #[error("{source_name}: [{scope}] key {key:?} is bound twice ({first} and {second})")]
    Duplicate {
        source_name: String,
        scope: &'static str,
        key: String,
        first: String,
        second: String,
    },
    #[error(
        "{source_name}: [{scope}] key {key:?} shadows the global STOP key; STOP must work in every mode"
    )]
    ShadowsStop {
        source_name: String,
        scope: &'static str,
        key: String,
    },
    #[error(
        "{source_name}: no key is bound to \"stop\" in [global]; a console without STOP is refused"
    )]
    NoStop { source_name: String },
    #[error("{source_name}: \"stop\" may only be bound in [global], found in [{scope}]")]
    StopNotGlobal {
        source_name: String,
        scope: &'static str,
    },
}

/// One entry as written in a keymap file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEntry {
    key: String,
    action: Action,
    #[serde(default)]
    desc: String,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawKeymap {
    #[serde(default)]
    global: Vec<RawEntry>,
    #[serde(default)]
    stopped: Vec<RawEntry>,
    #[serde(default)]
    disarmed: Vec<RawEntry>,
    #[serde(default)]
    idle: Vec<RawEntry>,
    #[serde(default)]
    jog: Vec<RawEntry>,
    #[serde(default)]
    init: Vec<RawEntry>,
    #[serde(default)]
    servo: Vec<RawEntry>,
    #[serde(default)]
    done: Vec<RawEntry>,
    #[serde(default)]
    failed: Vec<RawEntry>,
}

impl RawKeymap {
    fn scope(&self, s: Scope) -> &[RawEntry] {
        match s {
            Scope::Global => &self.global,
            Scope::Stopped => &self.stopped,
            Scope::Disarmed => &self.disarmed,
            Scope::Idle => &self.idle,
            Scope::Jog => &self.jog,
            Scope::Init => &self.init,
            Scope::Servo => &self.servo,
            Scope::Done => &self.done,
            Scope::Failed => &self.failed,
        }
    }
}

/// One effective binding.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Binding {
    pub scope: &'static str,
    pub key: String,
    pub action: String,
    pub desc: String,
}

/// The effective key bindings.
#[derive(Debug, Clone, PartialEq)]
pub struct Keymap {
    map: BTreeMap<(Scope, Key), (Action, String)>,
}

impl Keymap {
    /// The shipped default keymap.
    pub fn default_keymap() -> Result<Keymap, KeymapError> {
        Keymap::from_layers(&[("keymaps/default.toml", DEFAULT_KEYMAP)])
    }

    /// The default keymap with the file at `path` merged over it.
    pub fn load(path: &Path) -> Result<Keymap, KeymapError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| KeymapError::Parse {
            source_name: name.clone(),
            message: format!("cannot read: {e}"),
        })?;
        Keymap::from_layers(&[("keymaps/default.toml", DEFAULT_KEYMAP), (&name, &text)])
    }

    /// Merges layers in order: a later layer's (scope, key) replaces an
    /// earlier one; `action = "none"` removes it. Each layer on its own must
    /// be free of duplicates; the result must bind STOP in [global] and no
    /// mode binding may shadow it.
    pub fn from_layers(layers: &[(&str, &str)]) -> Result<Keymap, KeymapError> {
        let mut map: BTreeMap<(Scope, Key), (Action, String)> = BTreeMap::new();
        let mut last_name = String::new();
        for (name, text) in layers {
            last_name = (*name).to_string();
            let raw: RawKeymap = toml::from_str(text).map_err(|e| KeymapError::Parse {
                source_name: name.to_string(),
                message: one_line(&e, text),
            })?;
            let mut seen: BTreeMap<(Scope, Key), Action> = BTreeMap::new();
            for scope in Scope::ALL {
                for entry in raw.scope(scope) {
                    let key = Key::parse(&entry.key).map_err(|m| KeymapError::Parse {
                        source_name: name.to_string(),
                        message: format!("[{}] {m}", scope.name()),
                    })?;
                    if entry.action == Action::Stop && scope != Scope::Global {
                        return Err(KeymapError::StopNotGlobal {
                            source_name: name.to_string(),
                            scope: scope.name(),
                        });
                    }
                    if let Some(first) = seen.insert((scope, key), entry.action) {
                        return Err(KeymapError::Duplicate {
                            source_name: name.to_string(),
                            scope: scope.name(),
                            key: key.to_string(),
                            first: first.name(),
                            second: entry.action.name(),
                        });
                    }
                    if entry.action == Action::None {
                        map.remove(&(scope, key));
                    } else {
                        map.insert((scope, key), (entry.action, entry.desc.clone()));
                    }
                }
            }
        }
        let keymap = Keymap { map };
        let stops = keymap.stop_keys();
        if stops.is_empty() {
            return Err(KeymapError::NoStop {
                source_name: last_name,
            });
        }
        for ((scope, key), _) in keymap.map.iter() {
            if *scope != Scope::Global && stops.contains(key) {
                return Err(KeymapError::ShadowsStop {
                    source_name: last_name,
                    scope: scope.name(),
                    key: key.to_string(),
                });
            }
        }
        Ok(keymap)
    }

    /// Keys bound to STOP (global scope only, by construction).
    pub fn stop_keys(&self) -> Vec<Key> {
        self.map
            .iter()
            .filter(|((s, _), (a, _))| *s == Scope::Global && *a == Action::Stop)
            .map(|((_, k), _)| *k)
            .collect()
    }

    /// Whether this key is a STOP key. The input path asks this first,
    /// before modes, popups or scopes are considered.
    pub fn is_stop(&self, key: &Key) -> bool {
        matches!(
            self.map.get(&(Scope::Global, *key)),
            Some((Action::Stop, _))
        )
    }

    /// The action of `key` in `scope`: the mode's own binding first, then the global one.
    pub fn lookup(&self, scope: Scope, key: &Key) -> Option<Action> {
        self.map
            .get(&(scope, *key))
            .or_else(|| self.map.get(&(Scope::Global, *key)))
            .map(|(a, _)| *a)
    }

    /// The first key that triggers `action` in `scope` (for hints).
    pub fn key_for(&self, scope: Scope, action: Action) -> Option<Key> {
        let find = |s: Scope| {
            self.map
                .iter()
                .find(|((sc, _), (a, _))| *sc == s && *a == action)
                .map(|((_, k), _)| *k)
        };
        find(scope).or_else(|| find(Scope::Global))
    }

    /// Every binding, scope by scope, for `ctrvs keys` and the help popup.
    pub fn bindings(&self) -> Vec<Binding> {
        self.map
            .iter()
            .map(|((scope, key), (action, desc))| Binding {
                scope: scope.name(),
                key: key.to_string(),
                action: action.name(),
                desc: desc.clone(),
            })
            .collect()
    }

    /// Bindings visible in `scope`: its own, then global ones it does not override.
    pub fn bindings_for(&self, scope: Scope) -> Vec<Binding> {
        let mut own: Vec<Binding> = self
            .bindings()
            .into_iter()
            .filter(|b| b.scope == scope.name())
            .collect();
        if scope != Scope::Global {
            for b in self.bindings().into_iter().filter(|b| b.scope == "global") {
                if !own.iter().any(|o| o.key == b.key) {
                    own.push(b);
                }
            }
        }
        own
    }
}

/// TOML errors span several lines (with a source excerpt); an operator gets one.
fn one_line(e: &toml::de::Error, text: &str) -> String {
    let msg = e.message().trim().replace('\n', " ");
    match e.span() {
        Some(span) => {
            let line = text
                .get(..span.start)
                .map_or(1, |before| before.matches('\n').count() + 1);
            format!("line {line}: {msg}")
        }
        None => msg,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_parse_and_print_round_trip() {
        for text in [
            "space", "q", "?", "shift+up", "ctrl+c", "f1", "Q", "+", "esc",
        ] {
            let key = Key::parse(text).expect(text);
            let again = Key::parse(&key.to_string()).expect(text);
            assert_eq!(key, again, "{text}");
            assert_eq!(Key::from_event(&key.to_event()), Some(key), "{text}");
        }
    }

    #[test]
    fn uppercase_char_matches_event_with_or_without_shift() {
        let q = Key::parse("Q").expect("Q");
        let ev = KeyEvent::new(KeyCode::Char('Q'), KeyModifiers::NONE);
        assert_eq!(Key::from_event(&ev), Some(q));
    }

    #[test]
    fn every_action_has_a_file_name() {
        for a in Action::ALL {
            assert!(!a.name().is_empty(), "{a:?}");
        }
    }
}
