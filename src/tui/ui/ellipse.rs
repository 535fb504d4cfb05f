//! The Jacobian's manipulability ellipse on a Canvas: how far the marker
//! moves on the image per unit of motor motion, by direction. A thin
//! ellipse means a direction the robot can hardly move in (near-singular).

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::Color;
use ratatui::symbols::Marker;
use ratatui::widgets::Paragraph;
use ratatui::widgets::canvas::{Canvas, Line};

use super::{View, panel};
use crate::servo::{self, jacobian};

pub fn draw(f: &mut Frame, area: Rect, v: &View) {
    let block = panel("ellipse", v.theme);
    let Some(j) = v.snap.control.jacobian else {
        let inner = block.inner(area);
        f.render_widget(block, area);
        f.render_widget(Paragraph::new("no J yet").style(v.theme.dim()), inner);
        return;
    };
    let e = servo::ellipse(&jacobian::from_row_major(j));
    let r = e.major.abs().max(1e-9);
    let (a, b) = (e.major / r, e.minor / r);
    let (s, c) = e.angle_rad.sin_cos();
    let color = v.theme.color_of(Color::Cyan);
    let points: Vec<(f64, f64)> = (0..=48)
        .map(|k| {
            let t = f64::from(k) / 48.0 * std::f64::consts::TAU;
            let (x, y) = (a * t.cos(), b * t.sin());
            // Image v points down; the canvas y points up.
            (x * c - y * s, -(x * s + y * c))
        })
        .collect();
    let canvas = Canvas::default()
        .block(block)
        .marker(Marker::Braille)
        .x_bounds([-1.1, 1.1])
        .y_bounds([-1.1, 1.1])
        .paint(move |ctx| {
            for w in points.windows(2) {
                ctx.draw(&Line::new(w[0].0, w[0].1, w[1].0, w[1].1, color));
            }
            ctx.draw(&Line::new(-a * c, a * s, a * c, -a * s, Color::Reset));
        });
    f.render_widget(canvas, area);
}
