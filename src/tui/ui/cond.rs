//! Condition-number panel: current value and a log-scale sparkline over steps.

use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::widgets::{Paragraph, Sparkline};

use super::{View, num, panel};

pub fn draw(f: &mut Frame, area: Rect, v: &View) {
    let c = v.snap.control.cond;
    let known = v.snap.control.jacobian.is_some() && c.is_finite();
    let title = format!("cond {}", num(known.then_some(c), 0, 1));
    let block = panel(&title, v.theme);
    let inner = block.inner(area);
    f.render_widget(block, area);
    if inner.height == 0 {
        return;
    }
    let hist = &v.snap.cond_history;
    if hist.is_empty() {
        f.render_widget(Paragraph::new("no steps yet").style(v.theme.dim()), inner);
        return;
    }
    // log10 scale in hundredths, newest at the right edge.
    let width = inner.width as usize;
    let data: Vec<u64> = hist
        .iter()
        .skip(hist.len().saturating_sub(width))
        .map(|c| (c.max(1.0).log10() * 100.0).round() as u64)
        .collect();
    let [spark, axis] = Layout::vertical([Constraint::Min(1), Constraint::Length(1)]).areas(inner);
    let max = data.iter().copied().max().unwrap_or(100).max(100);
    f.render_widget(
        Sparkline::default()
            .data(&data)
            .max(max)
            .style(v.theme.accent()),
        spark,
    );
    let top = 10f64.powf(max as f64 / 100.0);
    f.render_widget(
        Paragraph::new(format!("log 1..{top:.0}")).style(v.theme.dim()),
        axis,
    );
}
