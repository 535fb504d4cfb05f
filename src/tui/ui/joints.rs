//! Joints panel: q1, q2 (mm) and q3 (degrees) as gauges against their
//! limits, and the motor link's status in the title.

use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;
use unicode_width::UnicodeWidthStr;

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
                // The value beside the bar, never on it: text over the bar
                // needs a colour of its own, and any fixed one (white, say)
                // vanishes on the terminal's background where the bar does
                // not reach (white on a light theme, as xterm's default).
                let [bar, text] = Layout::horizontal([
                    Constraint::Min(1),
                    Constraint::Length(label.width() as u16 + 1),
                ])
                .areas(*row);
                let (filled, track) = bar_text(ratio, bar.width);
                let line = Line::from(vec![
                    Span::styled(filled, Style::default().fg(t.color_of(color))),
                    Span::styled(track, t.dim()),
                ]);
                f.render_widget(Paragraph::new(line), bar);
                let style = if near { t.warn() } else { Style::default() };
                f.render_widget(Paragraph::new(format!(" {label}")).style(style), text);
            }
            _ => f.render_widget(Paragraph::new(label), *row),
        }
    }
}

/// A horizontal bar of `ratio` of `width` cells, in eighths of a cell, and
/// the shaded track of the cells it leaves, so the bar's full scale shows.
fn bar_text(ratio: f64, width: u16) -> (String, String) {
    const PARTIAL: [&str; 8] = ["", "▏", "▎", "▍", "▌", "▋", "▊", "▉"];
    let eighths = (ratio.clamp(0.0, 1.0) * f64::from(width) * 8.0).round() as usize;
    let mut filled = "█".repeat(eighths / 8);
    filled.push_str(PARTIAL[eighths % 8]);
    let used = eighths.div_ceil(8);
    (filled, "░".repeat(usize::from(width) - used))
}

#[cfg(test)]
mod tests {
    use super::bar_text;

    #[test]
    fn the_bar_fills_its_share_of_the_width_in_eighths() {
        let bar = |r, w| {
            let (filled, track) = bar_text(r, w);
            format!("{filled}|{track}")
        };
        assert_eq!(bar(0.0, 4), "|░░░░");
        assert_eq!(bar(1.0, 4), "████|");
        assert_eq!(bar(0.5, 4), "██|░░");
        assert_eq!(bar(0.0625, 10), "▋|░░░░░░░░░");
        assert_eq!(bar(2.0, 4), "████|", "clamped to the width");
    }
}
