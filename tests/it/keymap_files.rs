//! Every shipped keymap parses; every bad keymap in tests/invalid_keymaps/
//! fails with its own one-line error (invariant 4: bad input, clear error,
//! never a panic).

use std::path::Path;

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ctrvs::keymap::{Action, Key, Keymap, Scope};

#[test]
fn every_file_in_keymaps_parses_and_binds_stop_on_space() {
    let mut n = 0;
    for entry in std::fs::read_dir("keymaps").expect("keymaps/") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "toml") {
            let km = Keymap::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let space = Key::parse("space").expect("space");
            assert!(km.is_stop(&space), "{}: space is not STOP", path.display());
            n += 1;
        }
    }
    assert!(n >= 2, "expected default.toml and vim.toml");
}

#[test]
fn default_keys_are_the_documented_ones() {
    let km = Keymap::default_keymap().expect("default");
    let k = |s: &str| Key::parse(s).expect(s);
    assert_eq!(km.lookup(Scope::Servo, &k("space")), Some(Action::Stop));
    assert_eq!(km.lookup(Scope::Idle, &k("?")), Some(Action::Help));
    assert_eq!(km.lookup(Scope::Stopped, &k("q")), Some(Action::Quit));
    assert_eq!(km.lookup(Scope::Stopped, &k("R")), Some(Action::ResetStop));
    // Reset is not reachable outside STOPPED, arming not outside DISARMED.
    assert_eq!(km.lookup(Scope::Idle, &k("R")), None);
    assert_eq!(km.lookup(Scope::Stopped, &k("a")), None);
}

#[test]
fn vim_keymap_merges_over_the_default() {
    let km = Keymap::load(Path::new("keymaps/vim.toml")).expect("vim");
    let k = |s: &str| Key::parse(s).expect(s);
    assert_eq!(km.lookup(Scope::Idle, &k("h")), Some(Action::TargetLeft));
    assert_eq!(
        km.lookup(Scope::Idle, &k("1")),
        None,
        "unbound with action none"
    );
    assert_eq!(km.lookup(Scope::Idle, &k("X")), Some(Action::JogQ1Plus));
    assert_eq!(km.lookup(Scope::Idle, &k("a")), None, "a arms: see below");
    assert!(km.is_stop(&k("ctrl+s")));
    // Defaults not overridden survive the merge.
    assert_eq!(km.lookup(Scope::Disarmed, &k("a")), Some(Action::Arm));
}

/// Each invalid keymap's first line names the error it must produce.
#[test]
fn invalid_keymaps_fail_with_their_errors() {
    let mut n = 0;
    for entry in std::fs::read_dir("tests/invalid_keymaps").expect("dir") {
        let path = entry.expect("entry").path();
        let text = std::fs::read_to_string(&path).expect("read");
        let expected = text
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("# expect: "))
            .unwrap_or_else(|| panic!("{}: first line must be '# expect: ...'", path.display()))
            .trim()
            .to_string();
        let err = Keymap::load(&path).expect_err(&path.display().to_string());
        let msg = err.to_string();
        assert!(
            !msg.contains('\n'),
            "{}: not one line: {msg}",
            path.display()
        );
        assert!(
            msg.contains(&expected),
            "{}: expected {expected:?} in {msg:?}",
            path.display()
        );
        n += 1;
    }
    assert!(n >= 6, "only {n} invalid keymaps");
}

// Safety invariant 6: a keymap binds only keys a terminal can deliver, and
// its STOP key stops when pressed as the terminal really reports it.
// Row 1 of issue #9: `shift+x` as STOP (with space unbound) was accepted,
// shown as `x:STOP`, and never stopped, because crossterm reports shift+x
// as the character `X` (with SHIFT), not as `x` with SHIFT.

const SHIFT_X_STOP: &str = r#"
global = [
  { key = "space", action = "none" },
  { key = "shift+x", action = "stop", desc = "STOP" },
]
"#;

fn shift_x_keymap() -> Keymap {
    Keymap::from_layers(&[
        ("keymaps/default.toml", ctrvs::keymap::DEFAULT_KEYMAP),
        ("user.toml", SHIFT_X_STOP),
    ])
    .expect("shift+x keymap loads")
}

#[test]
fn invariant_6_shift_letter_stop_is_shown_and_works_as_the_uppercase_letter() {
    let km = shift_x_keymap();
    let stops: Vec<String> = km.stop_keys().iter().map(ToString::to_string).collect();
    assert_eq!(stops, ["X"], "the hint must show the key to press");
    // What terminals send for shift+x: 'X', with or without SHIFT reported.
    for mods in [KeyModifiers::SHIFT, KeyModifiers::NONE] {
        let ev = KeyEvent::new(KeyCode::Char('X'), mods);
        let key = Key::from_event(&ev).expect("a bindable key");
        assert!(km.is_stop(&key), "{mods:?}");
        for scope in [Scope::Idle, Scope::Servo, Scope::Jog, Scope::Init] {
            assert_eq!(km.lookup(scope, &key), Some(Action::Stop), "{scope:?}");
        }
    }
}

#[test]
fn invariant_6_every_shipped_binding_is_deliverable() {
    // Parsing normalises and refuses undeliverable keys, so a binding that
    // survives load round-trips through the event a terminal sends.
    for path in ["keymaps/default.toml", "keymaps/vim.toml"] {
        let km = Keymap::load(std::path::Path::new(path)).expect(path);
        for b in km.bindings() {
            let key = Key::parse(&b.key).expect(&b.key);
            assert_eq!(
                Key::from_event(&key.to_event()),
                Some(key),
                "{path}: {}",
                b.key
            );
        }
    }
}

#[test]
fn invariant_6_oversized_and_device_keymaps_are_refused_in_one_line() {
    for path in ["/dev/zero", "/dev/urandom"] {
        let err = Keymap::load(std::path::Path::new(path)).expect_err(path);
        let msg = err.to_string();
        assert!(
            msg.starts_with(path) && msg.contains("not a regular file"),
            "{msg}"
        );
    }
}

/// Safety invariant 1: the key that arms must not move a motor in IDLE, nor
/// may the key that leaves JOG, DONE or FAILED: a double press or a held
/// key would move right after. The vim keymap bound `a` (arm) to jog q1 in
/// IDLE until 2026-12-24; `a a` in DISARMED armed and jogged q1 by
/// -0.25 mm (seen in tmux). Refused at load, for every such pair.
#[test]
fn invariant_1_a_key_that_arms_or_leaves_a_mode_never_moves_in_the_next() {
    for (from, action, to) in ctrvs::keymap::QUIET_MODE_CHANGES {
        let key = Keymap::default_keymap()
            .expect("default")
            .key_for(from, action)
            .expect("a default key");
        for moving in [Action::JogQ2Plus, Action::InitJacobian, Action::ServoToggle] {
            let user = format!(
                "{} = [{{ key = \"{key}\", action = \"{}\" }}]",
                to.name(),
                moving.name()
            );
            let err = Keymap::from_layers(&[
                ("keymaps/default.toml", ctrvs::keymap::DEFAULT_KEYMAP),
                ("user.toml", &user),
            ])
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
            assert!(
                err.contains("it would move a motor unasked") && !err.contains('\n'),
                "{user}: {err:?}"
            );
        }
    }
    // The same key in a mode it does not lead to is fine (arm in DISARMED,
    // jog in JOG: JOG is entered by a jog, not by arming).
    Keymap::from_layers(&[
        ("keymaps/default.toml", ctrvs::keymap::DEFAULT_KEYMAP),
        (
            "user.toml",
            "jog = [{ key = \"a\", action = \"jog_q1_plus\" }]",
        ),
    ])
    .expect("a jogs only in JOG");
}
