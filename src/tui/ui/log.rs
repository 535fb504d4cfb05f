//! Event log panel: the newest lines of the app's log.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::Line;
use ratatui::widgets::Paragraph;

use super::{View, panel};

pub fn draw(f: &mut Frame, area: Rect, v: &View) {
    let rows = area.height.saturating_sub(2) as usize;
    let lines: Vec<Line> = v
        .app
        .log
        .iter()
        .rev()
        .take(rows)
        .rev()
        .map(|l| {
            if l.starts_with("STOP") {
                Line::styled(l.clone(), v.theme.warn())
            } else {
                Line::raw(l.clone())
            }
        })
        .collect();
    f.render_widget(Paragraph::new(lines).block(panel("events", v.theme)), area);
}
