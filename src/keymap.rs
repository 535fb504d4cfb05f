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

    /// Whether the action can start motion: a jog, the initialisation's
    /// jogs, or servoing (`servo_toggle` starts it from IDLE and DONE).
    pub fn can_move(self) -> bool {
        matches!(
            self,
            Action::JogQ1Plus
                | Action::JogQ1Minus
                | Action::JogQ2Plus
                | Action::JogQ2Minus
                | Action::JogQ3Plus
                | Action::JogQ3Minus
                | Action::InitJacobian
                | Action::ServoToggle
        )
    }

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
    /// Parses "ctrl+shift+up", "space", "Q", "?" ... and normalises the
    /// result to the one form a terminal reports for that key press
    /// ("shift+x" is "X"). A key no terminal can deliver (in the legacy
    /// input mode the console uses) is an error: binding it would show a
    /// hint for a key that never arrives (safety invariant 6).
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
                    (Some(c), None) => KeyName::Char(c),
                    _ => match lower.strip_prefix('f').and_then(|n| n.parse::<u8>().ok()) {
                        Some(n) if (1..=12).contains(&n) => KeyName::F(n),
                        _ => return Err(format!("unknown key {text:?}")),
                    },
                }
            }
        };
        Key {
            code,
            ctrl,
            alt,
            shift,
        }
        .deliverable()
        .map_err(|why| format!("key {text:?} {why}"))
    }

    /// The form crossterm reports for this key press, or why no terminal
    /// sends it. Terminals send shifted characters as the character itself
    /// and control characters as one byte, so e.g. shift+1, shift+space,
    /// ctrl+shift+x and ctrl+i (= tab) cannot be told apart from other keys.
    fn deliverable(self) -> Result<Key, String> {
        let Key {
            code,
            ctrl,
            alt,
            shift,
        } = self;
        let reject = |why: &str| Err(why.to_string());
        match code {
            KeyName::Char(c) if c.is_ascii_alphabetic() => {
                let upper = shift || c.is_ascii_uppercase();
                if ctrl {
                    let lower = c.to_ascii_lowercase();
                    if upper {
                        return reject(&format!(
                            "never arrives: terminals send ctrl+shift+{lower} as ctrl+{lower}"
                        ));
                    }
                    match lower {
                        'c' => {
                            return reject("is reserved: ctrl+c always stops the motors and quits");
                        }
                        'i' => return reject("never arrives: terminals send ctrl+i as tab"),
                        'm' => return reject("never arrives: terminals send ctrl+m as enter"),
                        _ => {}
                    }
                }
                let c = if upper {
                    c.to_ascii_uppercase()
                } else {
                    c.to_ascii_lowercase()
                };
                Ok(Key {
                    code: KeyName::Char(c),
                    ctrl,
                    alt,
                    shift: upper,
                })
            }
            KeyName::Char(' ') if shift => {
                reject("never arrives: terminals send shift+space as space")
            }
            KeyName::Char(c) => {
                if shift {
                    return reject(&format!(
                        "never arrives: bind the character shift+{c} types (e.g. \"!\" for shift+1)"
                    ));
                }
                // ctrl+space is NUL; ctrl+4..ctrl+7 are the bytes 0x1c..0x1f.
                if ctrl && !matches!(c, ' ' | '4'..='7') {
                    return reject(&format!("never arrives: terminals have no ctrl+{c}"));
                }
                Ok(self)
            }
            KeyName::Enter | KeyName::Backspace if ctrl || shift => {
                reject("never arrives: terminals send it without ctrl or shift")
            }
            KeyName::Tab if ctrl => reject("never arrives: terminals send ctrl+tab as tab"),
            KeyName::Esc if ctrl || alt || shift => {
                reject("never arrives: terminals send esc without modifiers")
            }
            _ => Ok(self),
        }
    }

    /// ctrl+c: always STOP and quit, whatever the keymap says.
    pub fn is_ctrl_c(ev: &KeyEvent) -> bool {
        matches!(ev.code, KeyCode::Char('c' | 'C')) && ev.modifiers.contains(KeyModifiers::CONTROL)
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
            KeyCode::Tab | KeyCode::BackTab => KeyName::Tab,
            KeyCode::Backspace => KeyName::Backspace,
            KeyCode::Home => KeyName::Home,
            KeyCode::End => KeyName::End,
            KeyCode::PageUp => KeyName::PageUp,
            KeyCode::PageDown => KeyName::PageDown,
            KeyCode::F(n) => KeyName::F(n),
            _ => return None,
        };
        // shift+tab arrives as its own code, BackTab.
        let m = if ev.code == KeyCode::BackTab {
            ev.modifiers | KeyModifiers::SHIFT
        } else {
            ev.modifiers
        };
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
            KeyName::Tab if self.shift => KeyCode::BackTab,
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
    #[error("{source_name}: no key quits in [{scope}]; bind \"quit\" in [global] or in [{scope}]")]
    NoQuit {
        source_name: String,
        scope: &'static str,
    },
    #[error(
        "{source_name}: key {key:?} does \"{}\" in [{from}] and \"{}\" in [{to}], the mode it leads to: pressed twice or held, it would move a motor unasked; bind one of them to another key",
        .first.name(),
        .then.name()
    )]
    MovesAfterModeChange {
        source_name: String,
        key: String,
        first: Action,
        from: &'static str,
        then: Action,
        to: &'static str,
    },
}

/// The keys that change the console's mode without moving anything, as
/// `tui::app::App` makes them: (the scope the key is pressed in, its action,
/// the scope it leads to). Such a key must not move a motor in the scope it
/// leads to: pressed twice, or held until the terminal repeats it, it would
/// (`a` arming and then jogging q1 in IDLE, as the vim keymap once bound
/// it). `tui::app`'s tests check this table against the app.
pub const QUIET_MODE_CHANGES: [(Scope, Action, Scope); 4] = [
    (Scope::Disarmed, Action::Arm, Scope::Idle),
    (Scope::Jog, Action::Cancel, Scope::Idle),
    (Scope::Done, Action::Cancel, Scope::Idle),
    (Scope::Failed, Action::Cancel, Scope::Idle),
];

/// One entry as written in a keymap file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEntry {
    key: String,
    action: Action,
    #[serde(default)]
    desc: String,
}

/// A keymap file: one list of entries per scope (`[[global]]`, `[[servo]]`,
/// ...). Scopes are [`Scope`]'s names, so the file format follows the one
/// enumeration of modes.
type RawKeymap = BTreeMap<Scope, Vec<RawEntry>>;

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
        let text = crate::textfile::read_bounded(path, crate::textfile::CONFIG_MAX_BYTES).map_err(
            |e| KeymapError::Parse {
                source_name: name.clone(),
                message: e.to_string(),
            },
        )?;
        Keymap::from_layers(&[("keymaps/default.toml", DEFAULT_KEYMAP), (&name, &text)])
    }

    /// Merges layers in order: a later layer's (scope, key) replaces an
    /// earlier one; `action = "none"` removes it. Each layer on its own must
    /// be free of duplicates; the result must bind STOP in [global], no
    /// mode binding may shadow it, and every mode must have a quit key.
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
            for (&scope, entries) in &raw {
                for entry in entries {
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
        if let Some(scope) = Scope::ALL
            .into_iter()
            .filter(|s| *s != Scope::Global)
            .find(|s| keymap.key_for(*s, Action::Quit).is_none())
        {
            return Err(KeymapError::NoQuit {
                source_name: last_name,
                scope: scope.name(),
            });
        }
        keymap.check_quiet_mode_changes(&last_name)?;
        Ok(keymap)
    }

    /// Refuses a key of a [`QUIET_MODE_CHANGES`] entry that can move a motor
    /// in the scope the change leads to.
    fn check_quiet_mode_changes(&self, source_name: &str) -> Result<(), KeymapError> {
        for (from, action, to) in QUIET_MODE_CHANGES {
            for (_, key) in self
                .map
                .keys()
                .filter(|(s, _)| *s == from || *s == Scope::Global)
            {
                if self.lookup(from, key) != Some(action) {
                    continue;
                }
                if let Some(then) = self.lookup(to, key).filter(|a| a.can_move()) {
                    return Err(KeymapError::MovesAfterModeChange {
                        source_name: source_name.to_string(),
                        key: key.to_string(),
                        first: action,
                        from: from.name(),
                        then,
                        to: to.name(),
                    });
                }
            }
        }
        Ok(())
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

    /// The modes whose own scope binds `key`, with what it does in each: a
    /// key pressed in a mode that has no use for it can say where it works.
    pub fn modes_binding(&self, key: &Key) -> Vec<(Scope, &str)> {
        self.map
            .iter()
            .filter(|((scope, k), _)| k == key && *scope != Scope::Global)
            .map(|((scope, _), (_, desc))| (*scope, desc.as_str()))
            .collect()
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
            "space",
            "q",
            "?",
            "shift+up",
            "ctrl+x",
            "f1",
            "Q",
            "+",
            "esc",
            "shift+tab",
            "ctrl+space",
            "alt+X",
            "ctrl+alt+k",
            "ctrl+shift+f5",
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
    fn shifted_letters_are_the_uppercase_letter_a_terminal_sends() {
        for (written, canonical) in [
            ("shift+x", "X"),
            ("SHIFT+x", "X"),
            ("shift+X", "X"),
            ("alt+shift+x", "alt+X"),
        ] {
            let key = Key::parse(written).expect(written);
            assert_eq!(key.to_string(), canonical, "{written}");
            // What crossterm reports for shift+x: the uppercase char, SHIFT set.
            let ev = KeyEvent::new(KeyCode::Char('X'), KeyModifiers::SHIFT);
            let got = Key::from_event(&ev).map(|k| k.to_string());
            assert_eq!(got.as_deref(), Some("X"), "{written}");
        }
    }

    #[test]
    fn keys_a_terminal_cannot_send_are_refused_with_the_reason() {
        for (text, why) in [
            ("ctrl+X", "ctrl+shift+x as ctrl+x"),
            ("ctrl+shift+x", "ctrl+shift+x as ctrl+x"),
            ("shift+space", "shift+space as space"),
            ("shift+1", "character shift+1 types"),
            ("ctrl+1", "no ctrl+1"),
            ("ctrl+i", "as tab"),
            ("ctrl+m", "as enter"),
            ("shift+enter", "without ctrl or shift"),
            ("ctrl+backspace", "without ctrl or shift"),
            ("ctrl+tab", "ctrl+tab as tab"),
            ("alt+esc", "esc without modifiers"),
            ("ctrl+c", "reserved"),
            ("ctrl+C", "ctrl+shift+c"),
        ] {
            let err = Key::parse(text).expect_err(text);
            assert!(err.contains(&format!("{text:?}")), "{text}: {err}");
            assert!(err.contains(why), "{text}: {err}");
        }
    }

    #[test]
    fn back_tab_is_shift_tab() {
        let ev = KeyEvent::new(KeyCode::BackTab, KeyModifiers::NONE);
        assert_eq!(Key::from_event(&ev), Key::parse("shift+tab").ok());
    }

    #[test]
    fn every_action_has_a_file_name() {
        for a in Action::ALL {
            assert!(!a.name().is_empty(), "{a:?}");
        }
    }
}
