//! Joints panel: q1, q2 (mm) and q3 (degrees) as gauges against their
//! limits, and the motor link's status in the title.

use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::Color;
use ratatui::widgets::{Gauge, Paragraph};

use super::{View, num, panel};
use crate::units::JOINT_NAMES;

pub fn draw(f: &mut Frame, area: Rect, v: &View) {
    let t = v.theme;
    let m = &v.snap.motors;
    let link = match (&m.last_error, v.snap.link_age_ms) {
        (Some(_), _) => "link ERROR",
        (None, Some(_)) => "link ok",
        (None, None) => "link -",
    };
    let title = format!(
        "joints · {} · {link}",
        if m.describe.is_empty() {
            "-"
        } else {
            &m.describe
        }
    );
    let block = panel(&title, t);
    let inner = block.inner(area);
    f.render_widget(block, area);
    let rows = Layout::vertical([Constraint::Length(1); 3]).split(inner);
    for i in 0..3 {
        let Some(row) = rows.get(i) else { break };
        let value = m.q.map(|q| if i == 2 { q[i].to_degrees() } else { q[i] });
        let (lo, hi) = v.limits[i];
        let unit = if i == 2 { "deg" } else { "mm " };
        let label = format!("{} {} {unit}", JOINT_NAMES[i], num(value, 7, 2));
        match value {
            Some(x) if hi > lo && row.width > 24 => {
                let ratio = ((x - lo) / (hi - lo)).clamp(0.0, 1.0);
                let near = !(0.05..=0.95).contains(&ratio);
                let color = if near { Color::Yellow } else { Color::Blue };
                let g = Gauge::default()
                    .ratio(ratio)
                    // White on the bar and off it: a label in the bar's own
                    // colour disappears where the bar covers it.
                    .label(ratatui::text::Span::styled(
                        label,
                        ratatui::style::Style::default().fg(t.color_of(Color::White)),
                    ))
                    .gauge_style(ratatui::style::Style::default().fg(t.color_of(color)));
                f.render_widget(g, *row);
            }
            _ => f.render_widget(Paragraph::new(label), *row),
        }
    }
}
