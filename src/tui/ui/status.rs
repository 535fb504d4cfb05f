//! The status bar: the mode word in reverse video and its reason, mock or
//! real, link age, loop rate, dropped frames, recording, and key hints from
//! the live keymap (so the hints cannot drift from the keys).

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;

use super::{View, num};
use crate::keymap::Action;
use crate::tui::app::Mode;

/// The hints shown per mode, most important first.
fn hint_actions(mode: Mode) -> &'static [Action] {
    match mode {
        Mode::Stopped => &[Action::Stop, Action::ResetStop, Action::Help, Action::Quit],
        Mode::Disarmed => &[Action::Stop, Action::Arm, Action::Help, Action::Quit],
        Mode::Idle => &[
            Action::Stop,
            Action::InitJacobian,
            Action::ServoToggle,
            Action::JogQ1Plus,
            Action::Help,
        ],
        Mode::Jog => &[
            Action::Stop,
            Action::JogStepToggle,
            Action::Cancel,
            Action::Help,
        ],
        Mode::Init => &[Action::Stop, Action::Help],
        Mode::Servo => &[
            Action::Stop,
            Action::ServoToggle,
            Action::CycleLaw,
            Action::Help,
        ],
        // What can come next: servo again, measure J again, or back to IDLE.
        Mode::Done => &[
            Action::Stop,
            Action::ServoToggle,
            Action::InitJacobian,
            Action::Cancel,
            Action::Help,
        ],
        Mode::Failed => &[
            Action::Stop,
            Action::InitJacobian,
            Action::Cancel,
            Action::Help,
        ],
    }
}

/// The recorder's word: REC while writing; REC FAILED with the rows lost
/// once a write failed (a full disk), whether recording is on or not,
/// because events (STOPs) are lost too.
fn record_word(recording: bool, s: &crate::runtime::telemetry::Snapshot) -> String {
    match (&s.record_failure, &s.record_path) {
        (Some(f), _) => format!("REC FAILED ({} rows lost)", f.lost_rows),
        (None, Some(_)) if recording => "REC".to_string(),
        _ => String::new(),
    }
}

pub fn draw(f: &mut Frame, area: Rect, v: &View) {
    let app = v.app;
    let t = v.theme;
    let width = area.width as usize;
    let mode = format!(" {} ", app.mode.word());
    let s = v.snap;
    let mut info = format!(
        " │ {} │ link {}ms │ {}Hz │ drop {}",
        s.rig.label(),
        num(s.link_age_ms.map(|a| a as f64), 4, 0).trim_start(),
        num(Some(s.loop_hz), 3, 0).trim_start(),
        s.dropped_frames
    );
    let rec = record_word(app.recording, s);
    if !rec.is_empty() {
        info.push_str(" │ ");
        info.push_str(&rec);
    }
    if app.frozen {
        info.push_str(" │ FROZEN");
    }
    // Hints come before the reason and the counters: the STOP key must always
    // be on screen.
    let mut hints = String::new();
    for a in hint_actions(app.mode) {
        if let Some(k) = v.keymap.key_for(app.mode.scope(), *a) {
            let word = match a {
                Action::Stop => "STOP".to_string(),
                Action::ServoToggle if app.mode == Mode::Servo => "pause".to_string(),
                Action::ServoToggle if app.mode == Mode::Done => "servo again".to_string(),
                Action::Cancel if matches!(app.mode, Mode::Done | Mode::Failed) => {
                    "idle".to_string()
                }
                Action::JogQ1Plus => "jog".to_string(),
                other => other.name().replace('_', " "),
            };
            let h = format!(" {k}:{word}");
            if mode.len() + hints.chars().count() + h.chars().count() + 3 > width {
                break;
            }
            hints.push_str(&h);
        }
    }
    let hints = if hints.is_empty() {
        hints
    } else {
        format!(" │{hints}")
    };
    let mut room = width.saturating_sub(mode.len() + hints.chars().count());
    let short = match rec.as_str() {
        "" => format!(" │ {}", s.rig.label()),
        rec => format!(" │ {} {rec}", s.rig.label()),
    };
    let info: String = if info.chars().count() <= room {
        info
    } else if short.chars().count() <= room {
        short
    } else {
        String::new()
    };
    room = room.saturating_sub(info.chars().count());
    let mut spans = vec![Span::styled(
        mode.clone(),
        t.mode(app.mode == Mode::Stopped),
    )];
    if matches!(app.mode, Mode::Stopped | Mode::Failed) && !app.reason.is_empty() && room > 4 {
        let reason: String = app.reason.chars().take(room - 1).collect();
        spans.push(Span::styled(format!(" {reason}"), t.warn()));
    }
    spans.push(Span::raw(info));
    spans.push(Span::styled(hints, t.dim()));
    f.render_widget(Paragraph::new(Line::from(spans)), area);
}
