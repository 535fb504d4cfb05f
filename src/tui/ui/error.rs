//! Feature-error panel: the current distance to the target and a chart of
//! it over the steps of this servo run.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::symbols::Marker;
use ratatui::widgets::{Axis, Chart, Dataset, GraphType, Paragraph};

use super::{View, num, panel};

pub fn draw(f: &mut Frame, area: Rect, v: &View) {
    let e = v.snap.control.error_px;
    let known = v.snap.control.step > 0 && e.is_finite();
    let title = format!("error {} px", num(known.then_some(e), 0, 1));
    let hist = &v.snap.error_history;
    let block = panel(&title, v.theme);
    if hist.iter().filter(|x| x.is_finite()).count() < 2 {
        let inner = block.inner(area);
        f.render_widget(block, area);
        f.render_widget(Paragraph::new("no steps yet").style(v.theme.dim()), inner);
        return;
    }
    let pts: Vec<(f64, f64)> = hist
        .iter()
        .enumerate()
        .filter(|(_, y)| y.is_finite())
        .map(|(i, y)| (i as f64, *y))
        .collect();
    let ymax = pts.iter().map(|p| p.1).fold(1.0_f64, f64::max);
    let xmax = (pts.len().max(2) - 1) as f64;
    let data = Dataset::default()
        .data(&pts)
        .graph_type(GraphType::Line)
        .marker(Marker::Braille)
        .style(v.theme.accent());
    let chart = Chart::new(vec![data])
        .block(block)
        .x_axis(Axis::default().bounds([0.0, xmax]))
        .y_axis(
            Axis::default()
                .bounds([0.0, ymax])
                .labels([String::from("0"), format!("{ymax:.0}")]),
        );
    f.render_widget(chart, area);
}
