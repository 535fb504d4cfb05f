//! Screen snapshots on TestBackend at 80x24 and 120x40 (insta): the layout,
//! the status bar's mode word and hints, the help popup generated from the
//! live keymap, the confirm popup, and panels dropping out when small.

use ctrvs::config::Config;
use ctrvs::keymap::{Action, Keymap};
use ctrvs::runtime::telemetry::{Activity, Observation, Snapshot, Thumbnail};
use ctrvs::servo::Pixel;
use ctrvs::tui::app::{App, Input, RuntimeEvent};
use ctrvs::tui::ui::{self, Theme, View};
use ctrvs::units::JointVector;
use ratatui::Terminal;
use ratatui::backend::TestBackend;

fn render(app: &App, snap: &Snapshot, w: u16, h: u16) -> String {
    let keymap = Keymap::default_keymap().expect("keymap");
    let view = View {
        app,
        snap,
        keymap: &keymap,
        theme: Theme::PLAIN,
        limits: [(20.0, 120.0), (0.0, 100.0), (-180.0, 180.0)],
    };
    let mut t = Terminal::new(TestBackend::new(w, h)).expect("terminal");
    t.draw(|f| ui::draw(f, &view)).expect("draw");
    format!("{}", t.backend())
}

/// A fixed, plausible mid-servo snapshot (no clocks in it).
fn servo_snapshot() -> Snapshot {
    let mut s = Snapshot {
        rig: ctrvs::hw::RigKind::Mock,
        link_age_ms: Some(12),
        loop_hz: 30.0,
        frames: 1234,
        dropped_frames: 2,
        record_path: Some("runs/run-x.csv".into()),
        ..Snapshot::default()
    };
    s.observation = Observation {
        frame: 1234,
        marker: Some(Pixel::new(402.5, 301.25)),
        contour: vec![(400, 299), (405, 299), (405, 304), (400, 304)],
        detect_ms: 3.5,
        ..Observation::default()
    };
    s.motors.describe = "mock".into();
    s.motors.q = Some(JointVector::new(48.5, 61.25, 0.3));
    s.motors.position_rad = Some(JointVector::new(-1.0, 9.0, 0.3));
    let c = &mut s.control;
    c.activity = Activity::Servo;
    c.law = "jo-cn".into();
    c.step = 17;
    c.target = Some(Pixel::new(320.0, 240.0));
    c.reference = Some(Pixel::new(394.5, 295.3));
    c.error_px = 102.4;
    c.jacobian = Some([-20.0, 35.0, 4.0, 30.0, 10.0, -60.0]);
    c.cond = 12.5;
    c.kappa = 0.42;
    c.pso_iterations = 7;
    c.quality = Some(0.93);
    c.steps_per_s = 28.0;
    c.init_progress = (6, 6);
    s.error_history = (0..17).map(|i| 250.0 - 8.8 * f64::from(i)).collect();
    s.cond_history = (0..17).map(|i| 10.0 + f64::from(i) * 0.2).collect();
    let (w, h) = (48, 38);
    let rgb = (0..w * h)
        .flat_map(|i| {
            let (x, y) = (i % w, i / w);
            [(120 + x * 2) as u8, (60 + y) as u8, 70]
        })
        .collect();
    s.thumbnail = Some(Thumbnail {
        width: w,
        height: h,
        rgb,
        source_size: (720.0, 576.0),
    });
    s
}

fn servo_app() -> App {
    let mut a = App::new(&Config::default());
    for act in [
        Action::ResetStop,
        Action::Confirm,
        Action::Arm,
        Action::InitJacobian,
    ] {
        a.update(Input::Action(act));
    }
    a.update(Input::Runtime(RuntimeEvent::InitDone(Ok(()))));
    a.update(Input::Action(Action::ServoToggle));
    a
}

#[test]
fn startup_stopped_80x24() {
    let app = App::new(&Config::default());
    let snap = Snapshot {
        rig: ctrvs::hw::RigKind::Mock,
        ..Snapshot::default()
    };
    let text = render(&app, &snap, 80, 24);
    assert!(text.contains(" STOPPED "), "mode word shown");
    assert!(
        text.contains("space:STOP"),
        "STOP hint from the live keymap"
    );
    insta::assert_snapshot!("startup_stopped_80x24", text);
}

#[test]
fn servo_80x24() {
    insta::assert_snapshot!(
        "servo_80x24",
        render(&servo_app(), &servo_snapshot(), 80, 24)
    );
}

#[test]
fn servo_120x40() {
    let text = render(&servo_app(), &servo_snapshot(), 120, 40);
    assert!(text.contains("SRVS-JO-CN"));
    assert!(text.contains("X"), "centroid drawn on the camera view");
    insta::assert_snapshot!("servo_120x40", text);
}

/// After a run the status bar names what can come next, from the live
/// keymap: servo again or measure J again after DONE, J again after
/// FAILED, and back to IDLE (until 2026-12-25 it offered only `n:cancel`).
#[test]
fn after_a_run_the_hints_say_what_can_come_next() {
    let mut done = servo_app();
    done.update(Input::Runtime(RuntimeEvent::ServoReached));
    let text = render(&done, &servo_snapshot(), 120, 40);
    let status = text.lines().nth(39).expect("status row");
    assert!(status.contains(" DONE "), "{status}");
    for hint in ["space:STOP", "s:servo again", "i:init jacobian", "n:idle"] {
        assert!(status.contains(hint), "{hint} missing: {status}");
    }
    let mut failed = servo_app();
    failed.update(Input::Runtime(RuntimeEvent::ServoFailed(
        "marker lost".into(),
    )));
    let text = render(&failed, &servo_snapshot(), 120, 40);
    let status = text.lines().nth(39).expect("status row");
    assert!(status.contains(" FAILED "), "{status}");
    for hint in ["space:STOP", "i:init jacobian", "n:idle"] {
        assert!(status.contains(hint), "{hint} missing: {status}");
    }
    assert!(!status.contains("servo again"), "{status}");
}

/// A run log that cannot write (a full disk) is never silent: the status
/// bar says REC FAILED with the rows lost, at 120 and at 80 columns.
#[test]
fn a_failing_run_log_shows_rec_failed_in_the_status_bar() {
    let mut snap = servo_snapshot();
    snap.record_failure = Some(ctrvs::record::WriteFailure {
        error: "No space left on device (os error 28)".into(),
        lost_rows: 42,
    });
    for (w, h) in [(120, 40), (80, 24)] {
        let text = render(&servo_app(), &snap, w, h);
        let status = text.lines().last().unwrap_or_default();
        assert!(
            status.contains("REC FAILED (42 rows lost)"),
            "{w}x{h}: {status}"
        );
    }
    let ok = render(&servo_app(), &servo_snapshot(), 120, 40);
    assert!(!ok.contains("REC FAILED"));
}

#[test]
fn camera_off_80x24() {
    let mut app = servo_app();
    app.update(Input::Action(Action::ToggleCamera));
    insta::assert_snapshot!("camera_off_80x24", render(&app, &servo_snapshot(), 80, 24));
}

#[test]
fn help_popup_lists_the_live_keymap_80x24() {
    let mut app = App::new(&Config::default());
    app.update(Input::Action(Action::Help));
    let text = render(&app, &Snapshot::default(), 80, 24);
    assert!(text.contains("clear STOP"), "stopped-mode binding listed");
    assert!(text.contains("STOP all motion"));
    insta::assert_snapshot!("help_stopped_80x24", text);
}

#[test]
fn confirm_reset_popup_120x40() {
    let mut app = App::new(&Config::default());
    app.update(Input::Action(Action::ResetStop));
    let text = render(&app, &Snapshot::default(), 120, 40);
    assert!(text.contains("Clear the STOP latch?"));
    insta::assert_snapshot!("confirm_reset_120x40", text);
}

#[test]
fn tiny_terminal_keeps_the_status_bar_and_never_panics() {
    let app = App::new(&Config::default());
    for (w, h) in [(20, 3), (40, 8), (60, 12), (1, 1)] {
        let text = render(&app, &servo_snapshot(), w, h);
        if w >= 9 {
            assert!(text.contains("STOPPED"), "{w}x{h}:\n{text}");
        }
    }
}

/// Found in a real xterm made small: at 60x15 every right-hand panel was
/// squeezed at once and the marker panel showed its border only. The
/// least needed panels now go first, so the marker's FOUND and the servo
/// line stay whole on short terminals.
#[test]
fn a_short_terminal_keeps_the_marker_and_servo_lines_whole() {
    for (w, h) in [(60, 15), (60, 13), (100, 16), (80, 18)] {
        let text = render(&servo_app(), &servo_snapshot(), w, h);
        assert!(text.contains("FOUND"), "{w}x{h}:\n{text}");
        assert!(text.contains("SRVS-JO-CN"), "{w}x{h}:\n{text}");
    }
}

#[test]
fn a_feed_that_stopped_says_no_frames_instead_of_found() {
    let mut snap = servo_snapshot();
    let live = render(&servo_app(), &snap, 120, 40);
    assert!(
        live.contains("FOUND") && !live.contains("NO FRAMES"),
        "{live}"
    );
    snap.loop_hz = 0.0;
    let stopped = render(&servo_app(), &snap, 120, 40);
    assert!(
        stopped.contains("NO FRAMES") && !stopped.contains("FOUND"),
        "{stopped}"
    );
    // Before the first frame there is nothing to call stopped.
    snap.frames = 0;
    assert!(!render(&servo_app(), &snap, 120, 40).contains("NO FRAMES"));
}

/// Whether a glyph reads on a dark and on a light terminal background
/// alike. The terminal's own colours (`Reset`) always contrast with each
/// other; a fixed white or black on the terminal's background vanishes on
/// one of the two (white text on xterm's default white, say), yellow and
/// the light colours are faint on white, and the terminal's own foreground
/// on a fixed background can be that background.
fn legible_on_any_background(cell: &ratatui::buffer::Cell) -> bool {
    use ratatui::style::{Color, Modifier};
    let drawing = cell
        .symbol()
        .chars()
        .all(|c| c == ' ' || ('\u{2500}'..='\u{259f}').contains(&c));
    if drawing || cell.modifier.contains(Modifier::REVERSED) {
        return true;
    }
    match (cell.fg, cell.bg) {
        (
            Color::White
            | Color::Black
            | Color::Gray
            | Color::Yellow
            | Color::LightYellow
            | Color::LightGreen
            | Color::LightCyan
            | Color::LightBlue
            | Color::LightMagenta
            | Color::LightRed,
            Color::Reset,
        ) => false,
        (Color::Reset, Color::Reset) => true,
        (Color::Reset, _) => false,
        (fg, bg) => fg != bg,
    }
}

/// The screens an operator sees, in colour: stopped, servoing, a joint near
/// its limit, both popups, each at 80x24 and 120x40.
fn operator_screens(ascii: bool) -> Vec<(String, ratatui::buffer::Buffer)> {
    let keymap = Keymap::default_keymap().expect("keymap");
    let theme = Theme {
        ascii,
        ..Theme::new(false, Some("truecolor"), ctrvs::config::CameraColors::Auto)
    };
    let mut near_limit = servo_snapshot();
    near_limit.motors.q = Some(JointVector::new(119.5, 0.5, 3.1));
    let mut help = App::new(&Config::default());
    help.update(Input::Action(Action::Help));
    let mut confirm = App::new(&Config::default());
    confirm.update(Input::Action(Action::ResetStop));
    let stopped = App::new(&Config::default());
    let servo = servo_app();
    let cases: [(&str, &App, &Snapshot); 5] = [
        ("stopped", &stopped, &Snapshot::default()),
        ("servo", &servo, &servo_snapshot()),
        ("near a limit", &servo, &near_limit),
        ("help", &help, &servo_snapshot()),
        ("confirm", &confirm, &servo_snapshot()),
    ];
    let mut screens = Vec::new();
    for (name, app, snap) in cases {
        for (w, h) in [(80, 24), (120, 40)] {
            let view = View {
                app,
                snap,
                keymap: &keymap,
                theme,
                limits: [(20.0, 120.0), (0.0, 100.0), (-180.0, 180.0)],
            };
            let mut t = Terminal::new(TestBackend::new(w, h)).expect("terminal");
            t.draw(|f| ui::draw(f, &view)).expect("draw");
            screens.push((format!("{name} {w}x{h}"), t.backend().buffer().clone()));
        }
    }
    screens
}

/// Found in xterm, whose default is black on white: the joints' values
/// were white on the terminal's background and could not be read. Every
/// text glyph of the console, in every screen of [`operator_screens`],
/// must read on a light background as on a dark one.
#[test]
fn every_glyph_reads_on_a_light_and_on_a_dark_terminal() {
    for (name, buf) in operator_screens(false) {
        for (i, cell) in buf.content.iter().enumerate() {
            assert!(
                legible_on_any_background(cell),
                "{name}: {:?} at cell {i} is {:?} on {:?}",
                cell.symbol(),
                cell.fg,
                cell.bg
            );
        }
    }
}

/// Found in xterm with a Latin-1 locale: every line, bar and dot arrived
/// as two or three stray characters and the layout fell apart. In ASCII
/// mode every cell of every screen is one ASCII character, and the
/// screens keep their layout: where the UTF-8 screen has a blank, a
/// letter or a digit, the ASCII one has the same.
#[test]
fn the_ascii_console_is_ascii_with_the_same_layout() {
    let unicode = operator_screens(false);
    for ((name, ascii), (_, utf8)) in operator_screens(true).iter().zip(&unicode) {
        for (i, (a, u)) in ascii.content.iter().zip(&utf8.content).enumerate() {
            assert!(
                a.symbol().is_ascii() && a.symbol().len() == 1,
                "{name}: cell {i} {:?}",
                a.symbol()
            );
            if u.symbol()
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == ' ')
            {
                assert_eq!(a.symbol(), u.symbol(), "{name}: cell {i}");
            }
        }
    }
}
