//! Camera view: the latest frame in half-block cells (two pixels per cell,
//! upper as foreground, lower as background), downsampled to the panel and
//! quantised to the 16 basic colours, with the detected contour, the
//! centroid, the target region and the next reference point drawn over it.
//! Under NO_COLOR the frame is drawn as a luminance ramp of characters.

use ratatui::Frame;
use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::style::{Color, Style};
use ratatui::widgets::Paragraph;

use super::{View, panel};
use crate::runtime::telemetry::Thumbnail;

/// The 16 ANSI colours and their usual RGB values.
const PALETTE: [(Color, [u8; 3]); 16] = [
    (Color::Black, [0, 0, 0]),
    (Color::Red, [170, 0, 0]),
    (Color::Green, [0, 170, 0]),
    (Color::Yellow, [170, 85, 0]),
    (Color::Blue, [0, 0, 170]),
    (Color::Magenta, [170, 0, 170]),
    (Color::Cyan, [0, 170, 170]),
    (Color::Gray, [170, 170, 170]),
    (Color::DarkGray, [85, 85, 85]),
    (Color::LightRed, [255, 85, 85]),
    (Color::LightGreen, [85, 255, 85]),
    (Color::LightYellow, [255, 255, 85]),
    (Color::LightBlue, [85, 85, 255]),
    (Color::LightMagenta, [255, 85, 255]),
    (Color::LightCyan, [85, 255, 255]),
    (Color::White, [255, 255, 255]),
];

const RAMP: &[u8] = b" .:-=+*#%@";

fn nearest(rgb: [u8; 3]) -> Color {
    let d = |p: &[u8; 3]| -> i32 {
        (0..3)
            .map(|i| {
                let x = i32::from(rgb[i]) - i32::from(p[i]);
                x * x
            })
            .sum()
    };
    PALETTE
        .iter()
        .min_by_key(|(_, p)| d(p))
        .map_or(Color::Black, |(c, _)| *c)
}

fn sample(t: &Thumbnail, fx: f64, fy: f64) -> [u8; 3] {
    let x = ((fx * t.width as f64) as usize).min(t.width.saturating_sub(1));
    let y = ((fy * t.height as f64) as usize).min(t.height.saturating_sub(1));
    let i = (y * t.width + x) * 3;
    match t.rgb.get(i..i + 3) {
        Some(p) => [p[0], p[1], p[2]],
        None => [0, 0, 0],
    }
}

fn paint_frame(buf: &mut Buffer, inner: Rect, t: &Thumbnail, color: bool) {
    let (w, h) = (f64::from(inner.width), f64::from(inner.height));
    for cy in 0..inner.height {
        for cx in 0..inner.width {
            let fx = (f64::from(cx) + 0.5) / w;
            let top = sample(t, fx, (f64::from(cy) + 0.25) / h);
            let bot = sample(t, fx, (f64::from(cy) + 0.75) / h);
            let Some(cell) = buf.cell_mut((inner.x + cx, inner.y + cy)) else {
                continue;
            };
            if color {
                cell.set_symbol("▀")
                    .set_style(Style::default().fg(nearest(top)).bg(nearest(bot)));
            } else {
                let lum =
                    |p: [u8; 3]| (u32::from(p[0]) * 3 + u32::from(p[1]) * 6 + u32::from(p[2])) / 10;
                let l = (lum(top) + lum(bot)) / 2;
                let i = (l as usize * (RAMP.len() - 1)) / 255;
                let ch = RAMP.get(i).copied().unwrap_or(b' ') as char;
                cell.set_char(ch);
            }
        }
    }
}

fn put(buf: &mut Buffer, inner: Rect, size: (f64, f64), p: (f64, f64), ch: char, style: Style) {
    if !(p.0.is_finite() && p.1.is_finite()) || size.0 <= 0.0 || size.1 <= 0.0 {
        return;
    }
    let cx = (p.0 / size.0 * f64::from(inner.width)).floor();
    let cy = (p.1 / size.1 * f64::from(inner.height)).floor();
    if cx < 0.0 || cy < 0.0 || cx >= f64::from(inner.width) || cy >= f64::from(inner.height) {
        return;
    }
    if let Some(cell) = buf.cell_mut((inner.x + cx as u16, inner.y + cy as u16)) {
        cell.set_char(ch).set_style(style);
    }
}

pub fn draw(f: &mut Frame, area: Rect, v: &View) {
    let t = v.theme;
    let block = panel("camera · c toggles", t);
    let inner = block.inner(area);
    f.render_widget(block, area);
    if inner.width < 4 || inner.height < 2 {
        return;
    }
    let size = v.snap.thumbnail.as_ref().map_or(
        (v.app.settings.image_size[0], v.app.settings.image_size[1]),
        |th| th.source_size,
    );
    let buf = f.buffer_mut();
    match &v.snap.thumbnail {
        Some(th) => paint_frame(buf, inner, th, t.color),
        None => {
            let note = Paragraph::new("no image (geometry-only source)").style(t.dim());
            ratatui::widgets::Widget::render(note, inner, buf);
        }
    }
    let overlay = |c: Color| {
        if t.color {
            Style::default().fg(c).bg(Color::Black)
        } else {
            Style::default()
        }
    };
    let o = &v.snap.observation;
    for &(x, y) in o.contour.iter().step_by(2) {
        put(
            buf,
            inner,
            size,
            (f64::from(x), f64::from(y)),
            '·',
            overlay(Color::LightGreen),
        );
    }
    let [tu, tv] = v.app.target;
    let r = (size.0 / f64::from(inner.width)).max(6.0);
    for (dx, dy, ch) in [(-r, 0.0, '('), (r, 0.0, ')'), (0.0, 0.0, '+')] {
        put(
            buf,
            inner,
            size,
            (tu + dx, tv + dy),
            ch,
            overlay(Color::Yellow),
        );
    }
    if let Some(rf) = v.snap.control.reference {
        put(
            buf,
            inner,
            size,
            (rf.x, rf.y),
            'o',
            overlay(Color::LightCyan),
        );
    }
    if let Some(m) = o.marker {
        put(
            buf,
            inner,
            size,
            (m.x, m.y),
            'X',
            overlay(Color::LightGreen),
        );
    }
}
