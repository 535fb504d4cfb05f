//! Event log panel: the newest lines of the app's log, word-wrapped to the
//! panel so a long STOP reason (a serial port's error, a worker's panic)
//! stays readable at 80 columns instead of being cut off.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::Line;
use ratatui::widgets::Paragraph;
use unicode_width::{UnicodeWidthChar, UnicodeWidthStr};

use super::{View, panel};

pub fn draw(f: &mut Frame, area: Rect, v: &View) {
    let rows = area.height.saturating_sub(2) as usize;
    let width = area.width.saturating_sub(2) as usize;
    // Newest last, whole entries only (a fragment without its start reads
    // as a message of its own); the newest alone is cut to the panel.
    let mut entries: Vec<Vec<Line>> = Vec::new();
    let mut used = 0;
    for l in v.app.log.iter().rev() {
        let style = if l.starts_with("STOP") {
            v.theme.warn()
        } else {
            ratatui::style::Style::default()
        };
        let mut parts: Vec<Line> = wrap(l, width)
            .into_iter()
            .map(|p| Line::styled(p, style))
            .collect();
        if used + parts.len() > rows {
            if entries.is_empty() {
                parts.truncate(rows);
                entries.push(parts);
            }
            break;
        }
        used += parts.len();
        entries.push(parts);
    }
    let lines: Vec<Line> = entries.into_iter().rev().flatten().collect();
    f.render_widget(Paragraph::new(lines).block(panel("events", v.theme)), area);
}

/// `text` in lines of at most `width` columns, broken at spaces; a word
/// wider than the panel is broken inside. Never empty.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let width = width.max(1);
    let mut out = Vec::new();
    let mut line = String::new();
    for word in text.split(' ') {
        let sep = usize::from(!line.is_empty());
        if line.width() + sep + word.width() <= width {
            if sep == 1 {
                line.push(' ');
            }
            line.push_str(word);
            continue;
        }
        if !line.is_empty() {
            out.push(std::mem::take(&mut line));
        }
        for c in word.chars() {
            if line.width() + c.width().unwrap_or(0) > width {
                out.push(std::mem::take(&mut line));
            }
            line.push(c);
        }
    }
    out.push(line);
    out
}

#[cfg(test)]
mod tests {
    use super::wrap;
    use unicode_width::UnicodeWidthStr;

    #[test]
    fn a_long_stop_reason_wraps_at_words_within_the_panel() {
        let reason =
            "STOP: motor link: read from /dev/ttyUSB0 failed: Broken pipe (device unplugged?)";
        let lines = wrap(reason, 36);
        assert!(lines.len() > 1);
        assert!(lines.iter().all(|l| l.width() <= 36), "{lines:?}");
        assert_eq!(lines.join(" "), reason, "nothing lost, words kept whole");
    }

    #[test]
    fn a_word_wider_than_the_panel_is_broken_inside() {
        let lines = wrap("/a/very/long/path/without/spaces", 10);
        assert!(lines.iter().all(|l| l.width() <= 10), "{lines:?}");
        assert_eq!(lines.concat(), "/a/very/long/path/without/spaces");
        assert_eq!(wrap("", 10), vec![String::new()]);
    }
}
