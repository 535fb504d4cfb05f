//! `ctrvs report RUN.csv --out DIR`: plots a console run log with the same
//! code as `ctrvs sim` (report::run_plots): per servo run, the image-space
//! trajectory with Jacobian ellipses, cond vs step, feature error and motor
//! increments (the paper's Figs. 8-9 and 12), as PNG and SVG, plus a summary
//! line per run and the run's events.

use std::path::Path;
use std::process::ExitCode;

use super::EXIT_BAD_INPUT;
use crate::config::Config;
use crate::hw::camera::silence_opencv_logs;
use crate::outfile::prepare_out_dir;
use crate::record::{RunFile, read_run};
use crate::servo::metrics::{cond_stats, trajectory_quality};
use crate::trace::StepRecord;

/// One servo run inside a session's log: consecutive step rows; a new run
/// starts where the step counter does not increase (servo restarted).
pub struct Segment<'a> {
    pub law: &'a str,
    pub rows: Vec<StepRecord>,
}

pub fn segments(run: &RunFile) -> Vec<Segment<'_>> {
    let mut out: Vec<Segment> = Vec::new();
    for (r, (_, law)) in run.steps.iter().zip(&run.step_modes) {
        let new = match out.last() {
            None => true,
            Some(s) => s.law != law.as_str() || s.rows.last().is_none_or(|p| r.step <= p.step),
        };
        if new {
            out.push(Segment {
                law,
                rows: Vec::new(),
            });
        }
        if let Some(s) = out.last_mut() {
            s.rows.push(r.clone());
        }
    }
    out
}

pub fn run(config: &Config, path: &Path, out: &Path) -> ExitCode {
    silence_opencv_logs();
    let run = match read_run(path) {
        Ok(r) => r,
        Err(e) => {
            crate::stdio::errln!("ctrvs: {e:#}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    for note in &run.notes {
        crate::stdio::errln!("ctrvs: {note}");
    }
    let segs = segments(&run);
    if segs.is_empty() {
        crate::stdio::errln!(
            "ctrvs: {}: no servo steps recorded ({} events); nothing to plot",
            path.display(),
            run.events.len()
        );
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    if let Err(e) = prepare_out_dir(out) {
        crate::stdio::errln!("ctrvs: --out {e}");
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    let image = (
        f64::from(config.camera.width),
        f64::from(config.camera.height),
    );
    let mut files = 0;
    crate::stdio::outln!(
        "{:<4} {:<7} {:>5} {:>9} {:>9} {:>9} {:>8}",
        "run",
        "law",
        "steps",
        "final px",
        "cond avg",
        "cond max",
        "quality"
    );
    for (i, s) in segs.iter().enumerate() {
        // run_plots makes the law text safe as part of a file name.
        let name = format!("{:02}_{}", i + 1, s.law);
        let title = format!("{} run {} ({})", path.display(), i + 1, s.law);
        match crate::report::run_plots(
            out,
            &name,
            &s.rows,
            &title,
            config.servo.target_radius_px,
            image,
        ) {
            Ok(n) => files += n,
            Err(e) => {
                crate::stdio::errln!("ctrvs: plotting run {}: {e:#}", i + 1);
                return ExitCode::FAILURE;
            }
        }
        let (avg, max) = cond_stats(&s.rows);
        let last = s.rows.last().map_or(f64::NAN, |r| r.error_px);
        crate::stdio::outln!(
            "{:<4} {:<7} {:>5} {:>9.2} {:>9.2} {:>9.2} {:>8.3}",
            i + 1,
            s.law,
            s.rows.len(),
            last,
            avg,
            max,
            trajectory_quality(&s.rows)
        );
    }
    crate::stdio::outln!("events:");
    for (t, mode, text) in &run.events {
        crate::stdio::outln!("  {t:>9.3}s {mode:<8} {text}");
    }
    crate::stdio::outln!("wrote {files} files to {}", out.display());
    ExitCode::SUCCESS
}
