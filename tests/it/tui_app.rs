//! The app as a pure state machine: every mode transition, STOP from every
//! mode, reset only with confirm (safety invariants 1 and 2).

use ctrvs::config::{Config, LawName};
use ctrvs::keymap::Action;
use ctrvs::tui::app::{App, Command, Input, Mode, Question, RuntimeEvent};

fn app() -> App {
    App::new(&Config::default())
}

fn act(app: &mut App, a: Action) -> Vec<Command> {
    app.update(Input::Action(a))
}

fn ev(app: &mut App, e: RuntimeEvent) -> Vec<Command> {
    app.update(Input::Runtime(e))
}

/// Drives a fresh app into `mode` through legal transitions only.
fn app_in(mode: Mode) -> App {
    let mut a = app();
    if mode == Mode::Stopped {
        return a;
    }
    act(&mut a, Action::ResetStop);
    act(&mut a, Action::Confirm);
    if mode == Mode::Disarmed {
        return a;
    }
    act(&mut a, Action::Arm);
    match mode {
        Mode::Idle => {}
        Mode::Jog => {
            act(&mut a, Action::JogQ1Plus);
        }
        Mode::Init => {
            act(&mut a, Action::InitJacobian);
        }
        Mode::Servo | Mode::Done | Mode::Failed => {
            act(&mut a, Action::InitJacobian);
            ev(&mut a, RuntimeEvent::InitDone(Ok(())));
            act(&mut a, Action::ServoToggle);
            match mode {
                Mode::Done => {
                    ev(&mut a, RuntimeEvent::ServoReached);
                }
                Mode::Failed => {
                    ev(&mut a, RuntimeEvent::ServoFailed("marker lost".into()));
                }
                _ => {}
            }
        }
        Mode::Stopped | Mode::Disarmed => unreachable!(),
    }
    assert_eq!(a.mode, mode, "setup reached {:?}", a.mode);
    a
}

#[test]
fn invariant_1_console_starts_stopped_and_unarmed() {
    let a = app();
    assert_eq!(a.mode, Mode::Stopped);
    assert!(!a.mode.armed());
    assert!(!a.reason.is_empty(), "the latch shows a reason");
}

#[test]
fn invariant_2_stop_from_every_mode_latches_and_commands_stop() {
    for mode in Mode::ALL {
        let mut a = app_in(mode);
        let cmds = act(&mut a, Action::Stop);
        assert_eq!(a.mode, Mode::Stopped, "from {mode:?}");
        assert!(
            matches!(cmds.as_slice(), [Command::Stop(_)]),
            "from {mode:?}: {cmds:?}"
        );
        assert!(a.reason.contains("STOP"), "{}", a.reason);
    }
}

#[test]
fn stop_goes_before_open_questions_and_help() {
    let mut a = app_in(Mode::Servo);
    act(&mut a, Action::Quit);
    assert_eq!(a.question, Some(Question::QuitArmed));
    assert!(matches!(
        act(&mut a, Action::Stop).as_slice(),
        [Command::Stop(_)]
    ));
    assert_eq!(a.mode, Mode::Stopped);
    assert_eq!(a.question, None);
    assert!(!a.quit);

    let mut a = app_in(Mode::Jog);
    act(&mut a, Action::Help);
    assert!(a.help);
    assert!(matches!(
        act(&mut a, Action::Stop).as_slice(),
        [Command::Stop(_)]
    ));
    assert_eq!(a.mode, Mode::Stopped);
}

#[test]
fn watchdog_stop_from_the_runtime_latches_every_armed_mode() {
    for mode in Mode::ALL {
        let mut a = app_in(mode);
        ev(&mut a, RuntimeEvent::Stopped("UI heartbeat lost".into()));
        assert_eq!(a.mode, Mode::Stopped, "from {mode:?}");
        if mode != Mode::Stopped {
            assert_eq!(a.reason, "UI heartbeat lost");
        }
    }
}

#[test]
fn reset_needs_confirmation_and_only_permits_arming() {
    let mut a = app();
    assert!(act(&mut a, Action::ResetStop).is_empty());
    assert_eq!(a.question, Some(Question::ResetStop));
    assert_eq!(a.mode, Mode::Stopped, "asking is not clearing");
    // Any other key leaves the question open and does nothing.
    assert!(act(&mut a, Action::Arm).is_empty());
    assert!(act(&mut a, Action::JogQ1Plus).is_empty());
    assert_eq!(a.mode, Mode::Stopped);
    // Cancel closes it: still stopped.
    act(&mut a, Action::Cancel);
    assert_eq!((a.mode, a.question), (Mode::Stopped, None));
    // Confirm without a question does nothing.
    assert!(act(&mut a, Action::Confirm).is_empty());
    assert_eq!(a.mode, Mode::Stopped);
    act(&mut a, Action::ResetStop);
    assert_eq!(act(&mut a, Action::Confirm), vec![Command::ClearStop]);
    assert_eq!(a.mode, Mode::Disarmed, "clearing only permits arming");
}

#[test]
fn invariant_1_no_motion_command_unless_armed_and_not_stopped() {
    let motion = [
        Action::JogQ1Plus,
        Action::JogQ2Minus,
        Action::JogQ3Plus,
        Action::InitJacobian,
        Action::ServoToggle,
    ];
    for mode in [Mode::Stopped, Mode::Disarmed] {
        for m in motion {
            let mut a = app_in(mode);
            let cmds = act(&mut a, m);
            assert!(
                !cmds.iter().any(|c| matches!(
                    c,
                    Command::Jog(_) | Command::InitJacobian | Command::ServoStart(_)
                )),
                "{mode:?} {m:?}: {cmds:?}"
            );
            assert_eq!(a.mode, mode);
        }
    }
}

#[test]
fn arm_disarm_jog_init_servo_done_failed_transitions() {
    let mut a = app_in(Mode::Disarmed);
    assert_eq!(act(&mut a, Action::Arm), vec![Command::Arm]);
    assert_eq!(a.mode, Mode::Idle);
    assert_eq!(act(&mut a, Action::Disarm), vec![Command::Disarm]);
    assert_eq!(a.mode, Mode::Disarmed);
    act(&mut a, Action::Arm);

    // Jog: fine step first, coarse after the toggle; Esc back to IDLE.
    let fine = act(&mut a, Action::JogQ2Plus);
    assert_eq!(a.mode, Mode::Jog);
    act(&mut a, Action::JogStepToggle);
    let coarse = act(&mut a, Action::JogQ2Plus);
    match (&fine[..], &coarse[..]) {
        ([Command::Jog(f)], [Command::Jog(c)]) => {
            assert!(f[1] > 0.0 && c[1] > f[1] && f[0] == 0.0 && f[2] == 0.0);
        }
        _ => panic!("{fine:?} {coarse:?}"),
    }
    act(&mut a, Action::Cancel);
    assert_eq!(a.mode, Mode::Idle);

    // Servo refuses without a Jacobian.
    assert!(act(&mut a, Action::ServoToggle).is_empty());
    assert_eq!(a.mode, Mode::Idle);

    // Init: failure -> FAILED, then init again -> IDLE.
    assert_eq!(
        act(&mut a, Action::InitJacobian),
        vec![Command::InitJacobian]
    );
    assert_eq!(a.mode, Mode::Init);
    ev(&mut a, RuntimeEvent::InitDone(Err("marker lost".into())));
    assert_eq!(a.mode, Mode::Failed);
    assert!(a.reason.contains("marker lost"));
    act(&mut a, Action::InitJacobian);
    ev(&mut a, RuntimeEvent::InitDone(Ok(())));
    assert_eq!(a.mode, Mode::Idle);

    // Servo, pause, resume, reach.
    assert_eq!(
        act(&mut a, Action::ServoToggle),
        vec![Command::ServoStart(LawName::JoCn)]
    );
    assert_eq!(a.mode, Mode::Servo);
    assert_eq!(act(&mut a, Action::ServoToggle), vec![Command::ServoPause]);
    assert_eq!(a.mode, Mode::Idle);
    act(&mut a, Action::ServoToggle);
    ev(&mut a, RuntimeEvent::ServoReached);
    assert_eq!(a.mode, Mode::Done);
    // From DONE: servo again, fail, Esc to IDLE.
    act(&mut a, Action::ServoToggle);
    ev(
        &mut a,
        RuntimeEvent::ServoFailed("cond above the hard limit".into()),
    );
    assert_eq!(a.mode, Mode::Failed);
    act(&mut a, Action::Cancel);
    assert_eq!(a.mode, Mode::Idle);
}

#[test]
fn late_runtime_reports_do_not_leave_stopped() {
    let mut a = app_in(Mode::Servo);
    act(&mut a, Action::Stop);
    ev(&mut a, RuntimeEvent::ServoReached);
    ev(&mut a, RuntimeEvent::InitDone(Ok(())));
    ev(&mut a, RuntimeEvent::ServoFailed("x".into()));
    assert_eq!(a.mode, Mode::Stopped);
}

#[test]
fn quit_asks_while_armed_and_stops_first() {
    let mut a = app();
    assert_eq!(
        act(&mut a, Action::Quit),
        vec![Command::Stop("operator quit".into()), Command::Quit]
    );
    assert!(a.quit);

    let mut a = app_in(Mode::Idle);
    assert!(act(&mut a, Action::Quit).is_empty());
    assert_eq!(a.question, Some(Question::QuitArmed));
    act(&mut a, Action::Cancel);
    assert!(!a.quit && a.mode == Mode::Idle);
    act(&mut a, Action::Quit);
    let cmds = act(&mut a, Action::Confirm);
    assert!(
        matches!(cmds.as_slice(), [Command::Stop(_), Command::Quit]),
        "{cmds:?}"
    );
    assert!(a.quit);
    assert_eq!(a.mode, Mode::Stopped);
}

#[test]
fn target_moves_are_clamped_to_the_image_and_centre_returns_home() {
    let mut a = app();
    for _ in 0..200 {
        act(&mut a, Action::TargetLeft);
        act(&mut a, Action::TargetUp);
    }
    assert_eq!(a.target, [0.0, 0.0]);
    act(&mut a, Action::TargetRight);
    assert_eq!(a.target, [10.0, 0.0]);
    assert_eq!(
        act(&mut a, Action::TargetCenter),
        vec![Command::SetTarget([320.0, 240.0])]
    );
}

#[test]
fn law_cycles_through_every_law() {
    let mut a = app();
    let mut seen = vec![a.law];
    for _ in 0..LawName::ALL.len() {
        act(&mut a, Action::CycleLaw);
        seen.push(a.law);
    }
    assert_eq!(
        seen,
        vec![
            LawName::JoCn,
            LawName::JoCnd,
            LawName::JoRobust,
            LawName::Mfvs,
            LawName::Gp,
            LawName::JoCn
        ]
    );
}

#[test]
fn help_popup_swallows_keys_until_closed() {
    let mut a = app_in(Mode::Idle);
    act(&mut a, Action::Help);
    assert!(act(&mut a, Action::JogQ1Plus).is_empty());
    assert_eq!(a.mode, Mode::Idle);
    act(&mut a, Action::Cancel);
    assert!(!a.help);
}

#[test]
fn messages_name_the_keys_of_the_live_keymap() {
    use ctrvs::keymap::Keymap;
    use ctrvs::tui::app::KeyHints;
    let default = Keymap::default_keymap().expect("default keymap");
    assert_eq!(KeyHints::from_keymap(&default), KeyHints::default());
    let vim = Keymap::load(std::path::Path::new("keymaps/vim.toml")).expect("vim");
    let custom = Keymap::from_layers(&[
        ("keymaps/default.toml", ctrvs::keymap::DEFAULT_KEYMAP),
        ("user.toml", "stopped = [{ key = \"R\", action = \"none\" }, { key = \"x\", action = \"reset_stop\" }]"),
    ])
    .expect("custom");
    for km in [vim, custom] {
        let keys = KeyHints::from_keymap(&km);
        let app = App::with_keys(&Config::default(), keys.clone());
        let first = app.log.front().cloned().unwrap_or_default();
        assert!(
            first.contains(&format!(
                "{} then {} to clear, {} to arm",
                keys.reset, keys.confirm, keys.arm
            )),
            "{first}"
        );
    }
    let keys = KeyHints::from_keymap(&Keymap::from_layers(&[
        ("keymaps/default.toml", ctrvs::keymap::DEFAULT_KEYMAP),
        ("user.toml", "stopped = [{ key = \"R\", action = \"none\" }, { key = \"x\", action = \"reset_stop\" }]"),
    ]).expect("custom"));
    assert_eq!(keys.reset, "x");
}

/// The keymap loader refuses a key of `QUIET_MODE_CHANGES` that moves in
/// the mode the change leads to (safety invariant 1); the table must be the
/// app's own: each entry changes the mode as it says without moving, and
/// every key that takes the app, without moving, into a mode where motion
/// can be asked is in it.
#[test]
fn invariant_1_the_quiet_mode_changes_are_the_apps() {
    use ctrvs::keymap::{QUIET_MODE_CHANGES, Scope};
    let mode_of = |scope: Scope| Mode::ALL.into_iter().find(|m| m.scope() == scope);
    let moves = |cmds: &[Command]| {
        cmds.iter().any(|c| {
            matches!(
                c,
                Command::Jog(_) | Command::InitJacobian | Command::ServoStart(_)
            )
        })
    };
    for (from, action, to) in QUIET_MODE_CHANGES {
        let mut a = app_in(mode_of(from).expect("a mode"));
        let cmds = act(&mut a, action);
        assert_eq!(Some(a.mode), mode_of(to), "{from:?} {action:?}");
        assert!(!moves(&cmds), "{from:?} {action:?}: {cmds:?}");
    }
    for mode in Mode::ALL {
        for action in Action::ALL {
            if action.can_move() || action == Action::Stop {
                continue;
            }
            let mut a = app_in(mode);
            let cmds = act(&mut a, action);
            if a.mode == mode || !a.mode.armed() || moves(&cmds) {
                continue;
            }
            assert!(
                QUIET_MODE_CHANGES.contains(&(mode.scope(), action, a.mode.scope())),
                "{mode:?} --{action:?}--> {:?} is not in QUIET_MODE_CHANGES",
                a.mode
            );
        }
    }
}
