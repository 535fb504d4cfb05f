//! The help popup, generated from the live keymap for the current mode (so
//! it cannot drift from the keys), and the yes/no question popup.

use ratatui::Frame;
use ratatui::layout::{Constraint, Flex, Layout, Rect};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Clear, Paragraph, Wrap};

use super::{View, panel};
use crate::keymap::Action;
use crate::tui::app::Question;

fn centered(area: Rect, w: u16, h: u16) -> Rect {
    let [r] = Layout::horizontal([Constraint::Length(w.min(area.width))])
        .flex(Flex::Center)
        .areas(area);
    let [r] = Layout::vertical([Constraint::Length(h.min(area.height))])
        .flex(Flex::Center)
        .areas(r);
    r
}

pub fn draw(f: &mut Frame, area: Rect, v: &View) {
    let scope = v.app.mode.scope();
    let bindings = v.keymap.bindings_for(scope);
    let mut lines = vec![Line::styled(
        format!(
            "keys in {} (this mode's first, then global)",
            v.app.mode.word()
        ),
        v.theme.dim(),
    )];
    for b in &bindings {
        let style = if b.action == Action::Stop.name() {
            v.theme.bad()
        } else {
            ratatui::style::Style::default()
        };
        lines.push(Line::from(vec![
            Span::styled(format!(" {:>7} ", b.key), style),
            Span::raw(b.desc.clone()),
        ]));
    }
    let h = (lines.len() as u16 + 2).min(area.height.saturating_sub(2));
    let r = centered(area, 52, h);
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(lines).block(panel("help · ? or esc closes", v.theme)),
        r,
    );
}

pub fn draw_question(f: &mut Frame, area: Rect, q: Question, v: &View) {
    let yes = v
        .keymap
        .key_for(v.app.mode.scope(), Action::Confirm)
        .map_or("-".to_string(), |k| k.to_string());
    let no = v
        .keymap
        .key_for(v.app.mode.scope(), Action::Cancel)
        .map_or("-".to_string(), |k| k.to_string());
    let r = centered(area, 50, 6);
    f.render_widget(Clear, r);
    let text = vec![
        Line::raw(q.text()),
        Line::styled(format!("{yes}: yes   {no}: no"), v.theme.warn()),
    ];
    f.render_widget(
        Paragraph::new(text)
            .wrap(Wrap { trim: true })
            .block(panel("confirm", v.theme)),
        r,
    );
}
