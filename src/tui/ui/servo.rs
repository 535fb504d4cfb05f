//! Servo panel: law, kappa, PSO iterations, step, trajectory quality so far,
//! Jacobian-initialisation progress.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::Line;
use ratatui::widgets::Paragraph;

use super::{View, num, panel};
use crate::tui::app::Mode;

pub fn draw(f: &mut Frame, area: Rect, v: &View) {
    let c = &v.snap.control;
    let app = v.app;
    let jog = if app.coarse { "coarse" } else { "fine" };
    let l1 = format!(
        "{:<11} κ{} PSO{:>3} step{:>4}",
        app.law.paper_name(),
        num(Some(c.kappa), 5, 2),
        c.pso_iterations.min(999),
        c.step.min(9999)
    );
    let (done, all) = c.init_progress;
    let j = if app.jacobian_ready {
        "J ready"
    } else if app.mode == Mode::Init {
        "J init"
    } else {
        "no J"
    };
    let l2 = format!(
        "{j} {done}/{all} quality{} jog {jog} {}st/s",
        num(c.quality, 6, 2),
        num(Some(c.steps_per_s), 4, 1)
    );
    f.render_widget(
        Paragraph::new(vec![Line::raw(l1), Line::raw(l2)]).block(panel("servo", v.theme)),
        area,
    );
}
