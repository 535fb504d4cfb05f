//! The console's screen: one file per panel, laid out from 80x24 up; panels
//! drop out when the terminal is too small for them.

pub mod ascii;
pub mod camera;
pub mod cond;
pub mod ellipse;
pub mod error;
pub mod help;
pub mod joints;
pub mod log;
pub mod marker;
pub mod servo;
pub mod status;
pub mod theme;

use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::widgets::{Block, Borders};

use crate::keymap::Keymap;
use crate::runtime::telemetry::Snapshot;
use crate::tui::app::App;

pub use theme::Theme;

/// What every panel draws from.
pub struct View<'a> {
    pub app: &'a App,
    pub snap: &'a Snapshot,
    pub keymap: &'a Keymap,
    pub theme: Theme,
    /// Joint limits for the gauges: (min, max) mm, mm, deg.
    pub limits: [(f64, f64); 3],
}

/// A bordered block with a title.
pub fn panel<'a>(title: &'a str, theme: Theme) -> Block<'a> {
    Block::default()
        .borders(Borders::ALL)
        .title(title)
        .title_style(theme.title())
        .border_style(theme.dim())
}

/// Draws the whole screen.
pub fn draw(f: &mut Frame, v: &View) {
    let area = f.area();
    let [main, status_area] =
        Layout::vertical([Constraint::Min(0), Constraint::Length(1)]).areas(area);
    status::draw(f, status_area, v);
    if main.height >= 8 && main.width >= 40 {
        draw_main(f, main, v);
    }
    if v.app.help {
        help::draw(f, area, v);
    }
    if let Some(q) = v.app.question {
        help::draw_question(f, area, q, v);
    }
    if v.theme.ascii {
        ascii::asciify(f.buffer_mut());
    }
}

fn draw_main(f: &mut Frame, area: Rect, v: &View) {
    let show_camera = v.app.camera_view && area.width >= 72 && area.height >= 14;
    let (left, right) = if show_camera {
        let [l, r] = Layout::horizontal([Constraint::Percentage(48), Constraint::Percentage(52)])
            .areas(area);
        (Some(l), r)
    } else {
        (None, area)
    };
    if let Some(left) = left {
        let [cam, log_area] =
            Layout::vertical([Constraint::Min(6), Constraint::Length(log_rows(area))]).areas(left);
        camera::draw(f, cam, v);
        log::draw(f, log_area, v);
    }
    let tall = right.height >= 30;
    let mut rows = vec![
        Constraint::Length(3),
        Constraint::Length(5),
        Constraint::Length(4),
        Constraint::Min(5),
    ];
    if tall {
        rows.push(Constraint::Min(8));
    }
    if left.is_none() {
        rows.push(Constraint::Length(log_rows(area)));
    }
    let parts = Layout::vertical(rows).split(right);
    marker::draw(f, parts[0], v);
    joints::draw(f, parts[1], v);
    servo::draw(f, parts[2], v);
    if tall {
        let [c, e] = Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)])
            .areas(parts[3]);
        cond::draw(f, c, v);
        ellipse::draw(f, e, v);
        error::draw(f, parts[4], v);
    } else {
        let [c, e, er] = Layout::horizontal([
            Constraint::Percentage(34),
            Constraint::Percentage(30),
            Constraint::Percentage(36),
        ])
        .areas(parts[3]);
        cond::draw(f, c, v);
        ellipse::draw(f, e, v);
        error::draw(f, er, v);
    }
    if left.is_none()
        && let Some(log_area) = parts.last()
    {
        log::draw(f, *log_area, v);
    }
}

fn log_rows(area: Rect) -> u16 {
    if area.height >= 36 { 10 } else { 6 }
}

/// A fixed-width number, or dashes when unknown.
pub fn num(v: Option<f64>, width: usize, prec: usize) -> String {
    match v.filter(|x| x.is_finite()) {
        Some(x) => format!("{x:>width$.prec$}"),
        None => format!("{:>width$}", "-"),
    }
}
