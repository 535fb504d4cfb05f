//! Marker panel: position, found or lost (or no frames coming), detection
//! time.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;

use super::{View, num, panel};

pub fn draw(f: &mut Frame, area: Rect, v: &View) {
    let o = &v.snap.observation;
    let t = v.theme;
    let (u, vv) = match o.marker {
        Some(m) => (Some(m.x), Some(m.y)),
        None => (None, None),
    };
    // Frames came and have stopped (a stream whose sender went, a
    // device unplugged): the position shown is the last one seen.
    let state = if v.snap.frames > 0 && v.snap.loop_hz == 0.0 {
        Span::styled("NO FRAMES", t.bad())
    } else if o.marker.is_some() {
        Span::styled("FOUND", t.good())
    } else if o.frame == 0 && o.grabbed_at.is_none() {
        Span::styled("-----", t.dim())
    } else {
        Span::styled(format!("LOST {:>3}", o.lost_frames.min(999)), t.bad())
    };
    let line = Line::from(vec![
        Span::raw(format!("u{} v{} ", num(u, 6, 1), num(vv, 6, 1))),
        state,
        Span::raw(format!(" {}ms #{}", num(Some(o.detect_ms), 5, 1), o.frame)),
    ]);
    f.render_widget(Paragraph::new(line).block(panel("marker", t)), area);
}
