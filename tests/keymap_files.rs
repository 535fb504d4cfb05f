//! Every shipped keymap parses; every bad keymap in tests/invalid_keymaps/
//! fails with its own one-line error (invariant 4: bad input, clear error,
//! never a panic).

use std::path::Path;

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
    assert_eq!(km.lookup(Scope::Idle, &k("A")), Some(Action::JogQ1Plus));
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
