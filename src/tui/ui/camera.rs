//! Camera view: the latest frame in half-block cells (two pixels per cell,
//! upper as foreground, lower as background), downsampled to the panel, in
//! 24-bit colour, the 256-colour palette or the 16 basic colours (the
//! theme's image depth), with the detected contour, the centroid, the
//! target region and the next reference point drawn over it. Under NO_COLOR
//! the frame is drawn as a luminance ramp of characters.

use ratatui::Frame;
use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::style::{Color, Style};
use ratatui::widgets::Paragraph;

use super::theme::ImageDepth;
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

/// The xterm 256-colour palette: a 6x6x6 cube (16..=231) and a 24-step grey
/// ramp (232..=255); the nearer of the best cube and the best grey.
fn xterm256(rgb: [u8; 3]) -> Color {
    const LEVELS: [i32; 6] = [0, 95, 135, 175, 215, 255];
    let nearest_level = |v: u8| {
        (0..6)
            .min_by_key(|&i| (LEVELS[i] - i32::from(v)).abs())
            .unwrap_or(0)
    };
    let idx = rgb.map(nearest_level);
    let cube = idx.map(|i| LEVELS[i]);
    let dist = |p: [i32; 3]| -> i32 { (0..3).map(|i| (p[i] - i32::from(rgb[i])).pow(2)).sum() };
    let mean = rgb.iter().map(|&v| i32::from(v)).sum::<i32>() / 3;
    let grey_step = ((mean - 8) as f64 / 10.0).round().clamp(0.0, 23.0) as i32;
    let grey = 8 + 10 * grey_step;
    if dist([grey; 3]) < dist(cube) {
        Color::Indexed(232 + grey_step as u8)
    } else {
        Color::Indexed(16 + (36 * idx[0] + 6 * idx[1] + idx[2]) as u8)
    }
}

/// The cell colour for a pixel at the given depth.
fn cell_color(rgb: [u8; 3], depth: ImageDepth) -> Color {
    match depth {
        ImageDepth::TrueColor => Color::Rgb(rgb[0], rgb[1], rgb[2]),
        ImageDepth::Ansi256 => xterm256(rgb),
        ImageDepth::Basic16 => nearest(rgb),
    }
}

/// The mean colour of the thumbnail over the fractions `x` and `y` of its
/// width and height (at least one pixel): a half cell shows the mean of what
/// it covers, not one pixel of it, so it does not flicker with the camera's
/// noise (each changed cell is bytes sent to the terminal again) and a
/// small spot does not fall between samples.
fn average(t: &Thumbnail, x: (f64, f64), y: (f64, f64)) -> [u8; 3] {
    let span = |(a, b): (f64, f64), n: usize| {
        let lo = ((a * n as f64) as usize).min(n.saturating_sub(1));
        let hi = ((b * n as f64).ceil() as usize).clamp(lo + 1, n.max(1));
        lo..hi
    };
    let (xs, ys) = (span(x, t.width), span(y, t.height));
    let mut sum = [0u32; 3];
    let mut n = 0u32;
    for yy in ys {
        for xx in xs.clone() {
            let i = (yy * t.width + xx) * 3;
            if let Some(p) = t.rgb.get(i..i + 3) {
                for c in 0..3 {
                    sum[c] += u32::from(p[c]);
                }
                n += 1;
            }
        }
    }
    if n == 0 {
        return [0, 0, 0];
    }
    sum.map(|v| ((v + n / 2) / n) as u8)
}

/// Paints the thumbnail into `inner`; `depth` None = characters (NO_COLOR).
fn paint_frame(buf: &mut Buffer, inner: Rect, t: &Thumbnail, depth: Option<ImageDepth>) {
    let (w, h) = (f64::from(inner.width), f64::from(inner.height));
    for cy in 0..inner.height {
        for cx in 0..inner.width {
            let x = (f64::from(cx) / w, (f64::from(cx) + 1.0) / w);
            let y = |from: f64, to: f64| ((f64::from(cy) + from) / h, (f64::from(cy) + to) / h);
            let top = average(t, x, y(0.0, 0.5));
            let bot = average(t, x, y(0.5, 1.0));
            let Some(cell) = buf.cell_mut((inner.x + cx, inner.y + cy)) else {
                continue;
            };
            if let Some(depth) = depth {
                cell.set_symbol("▀").set_style(
                    Style::default()
                        .fg(cell_color(top, depth))
                        .bg(cell_color(bot, depth)),
                );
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
        Some(th) => paint_frame(buf, inner, th, t.color.then_some(t.image)),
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

#[cfg(test)]
mod tests {
    use super::super::Theme;
    use super::*;

    /// A 4x2 frame: one colour per 1x2 column, so each cell of a 4x1 panel
    /// shows one column (upper pixel as foreground, lower as background).
    fn known_frame() -> Thumbnail {
        let top = [[200, 40, 30], [90, 140, 60], [250, 250, 250], [12, 12, 12]];
        let bottom = [[120, 10, 10], [30, 60, 200], [128, 128, 128], [255, 200, 0]];
        let rgb = top.iter().chain(bottom.iter()).flatten().copied().collect();
        Thumbnail {
            width: 4,
            height: 2,
            rgb,
            source_size: (4.0, 2.0),
        }
    }

    fn painted(depth: Option<ImageDepth>) -> Buffer {
        let area = Rect::new(0, 0, 4, 1);
        let mut buf = Buffer::empty(area);
        paint_frame(&mut buf, area, &known_frame(), depth);
        buf
    }

    #[test]
    fn true_colour_cells_carry_the_frame_exactly() {
        let buf = painted(Some(ImageDepth::TrueColor));
        let t = known_frame();
        for x in 0..4u16 {
            let cell = &buf[(x, 0)];
            let px = |row: usize| {
                let i = (row * 4 + x as usize) * 3;
                Color::Rgb(t.rgb[i], t.rgb[i + 1], t.rgb[i + 2])
            };
            assert_eq!(cell.symbol(), "▀");
            assert_eq!(cell.fg, px(0), "column {x} top");
            assert_eq!(cell.bg, px(1), "column {x} bottom");
        }
    }

    #[test]
    fn the_256_colour_palette_takes_the_nearest_cube_or_grey() {
        let buf = painted(Some(ImageDepth::Ansi256));
        // [200,40,30] -> cube levels (215,0,0): 16 + 36*4 = 160.
        assert_eq!(buf[(0, 0)].fg, Color::Indexed(160));
        // [128,128,128] -> grey 128 (232 + 12) beats cube 135.
        assert_eq!(buf[(2, 0)].bg, Color::Indexed(244));
        // [255,200,0] -> cube (255,215,0): 16 + 36*5 + 6*4 = 220.
        assert_eq!(buf[(3, 0)].bg, Color::Indexed(220));
        // Two tissue-like reds that 16 colours merge stay apart in 256.
        let basic = painted(Some(ImageDepth::Basic16));
        assert_eq!(basic[(0, 0)].fg, basic[(0, 0)].bg);
        assert_ne!(buf[(0, 0)].fg, buf[(0, 0)].bg);
    }

    #[test]
    fn no_color_draws_characters_only() {
        let buf = painted(None);
        for x in 0..4u16 {
            assert_eq!(buf[(x, 0)].fg, Color::Reset);
            assert_ne!(buf[(x, 0)].symbol(), "▀");
        }
    }

    #[test]
    fn auto_depth_follows_colorterm_and_no_color_wins() {
        use crate::config::CameraColors;
        let auto = |ct| Theme::new(false, ct, CameraColors::Auto).image;
        assert_eq!(auto(Some("truecolor")), ImageDepth::TrueColor);
        assert_eq!(auto(Some("24bit")), ImageDepth::TrueColor);
        assert_eq!(auto(None), ImageDepth::Ansi256);
        assert_eq!(
            Theme::new(false, Some("truecolor"), CameraColors::Basic16).image,
            ImageDepth::Basic16
        );
        assert!(!Theme::new(true, Some("truecolor"), CameraColors::Auto).color);
    }
}
