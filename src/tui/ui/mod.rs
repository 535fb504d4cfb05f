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
    let panels = right_column(right.height, left.is_none(), log_rows(area), tall);
    let parts = Layout::vertical(panels.iter().map(|&(_, c)| c)).split(right);
    for (&(panel, _), &part) in panels.iter().zip(parts.iter()) {
        match panel {
            Panel::Marker => marker::draw(f, part, v),
            Panel::Joints => joints::draw(f, part, v),
            Panel::Servo => servo::draw(f, part, v),
            Panel::Charts if tall => {
                let [c, e] =
                    Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)])
                        .areas(part);
                cond::draw(f, c, v);
                ellipse::draw(f, e, v);
            }
            Panel::Charts => {
                let [c, e, er] = Layout::horizontal([
                    Constraint::Percentage(34),
                    Constraint::Percentage(30),
                    Constraint::Percentage(36),
                ])
                .areas(part);
                cond::draw(f, c, v);
                ellipse::draw(f, e, v);
                error::draw(f, er, v);
            }
            Panel::Error => error::draw(f, part, v),
            Panel::Events => log::draw(f, part, v),
        }
    }
}

/// A panel of the right-hand column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Panel {
    Marker,
    Joints,
    Servo,
    /// cond and the ellipse, with the error chart beside them unless `tall`.
    Charts,
    /// The error chart in a row of its own (`tall`).
    Error,
    Events,
}

/// The right-hand column's panels, top to bottom, that fit in `height`
/// rows. When it is short the least needed go first (the error chart of
/// its own row, the charts, the events, then the joints), so that what
/// the operator must see, the marker's FOUND / LOST and the servo line,
/// stays whole at any size: before, every panel was squeezed at once and
/// at 60x15 the marker panel showed its border only.
fn right_column(
    height: u16,
    with_events: bool,
    events_rows: u16,
    tall: bool,
) -> Vec<(Panel, Constraint)> {
    // (panel, rows it takes, constraint), in screen order.
    let mut panels = vec![
        (Panel::Marker, 3, Constraint::Length(3)),
        (Panel::Joints, 5, Constraint::Length(5)),
        (Panel::Servo, 4, Constraint::Length(4)),
        (Panel::Charts, 5, Constraint::Min(5)),
    ];
    if tall {
        panels.push((Panel::Error, 8, Constraint::Min(8)));
    }
    if with_events {
        panels.push((Panel::Events, events_rows, Constraint::Length(events_rows)));
    }
    let fits = |panels: &[(Panel, u16, Constraint)]| {
        panels.iter().map(|&(_, rows, _)| rows).sum::<u16>() <= height
    };
    for gone in [Panel::Error, Panel::Charts, Panel::Events, Panel::Joints] {
        if fits(&panels) {
            break;
        }
        panels.retain(|&(p, _, _)| p != gone);
        if gone == Panel::Charts {
            // Without the charts the events take what is left, 3 rows at least.
            for panel in panels.iter_mut().filter(|(p, _, _)| *p == Panel::Events) {
                *panel = (Panel::Events, 3, Constraint::Min(3));
            }
        }
    }
    panels.into_iter().map(|(p, _, c)| (p, c)).collect()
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

#[cfg(test)]
mod tests {
    use super::*;

    fn names(height: u16, with_events: bool) -> Vec<Panel> {
        right_column(height, with_events, 6, height >= 30)
            .into_iter()
            .map(|(p, _)| p)
            .collect()
    }

    #[test]
    fn a_short_column_drops_the_charts_then_the_events_then_the_joints() {
        use Panel::*;
        assert_eq!(
            names(40, true),
            [Marker, Joints, Servo, Charts, Error, Events]
        );
        assert_eq!(names(23, true), [Marker, Joints, Servo, Charts, Events]);
        assert_eq!(names(22, true), [Marker, Joints, Servo, Events]);
        assert_eq!(names(15, true), [Marker, Joints, Servo, Events]);
        assert_eq!(names(14, true), [Marker, Joints, Servo]);
        assert_eq!(names(11, true), [Marker, Servo]);
        assert_eq!(names(17, false), [Marker, Joints, Servo, Charts]);
    }
}
