//! What a study prints and writes: the stdout table, the `--json` line, one
//! CSV per run and `summary.csv`.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use serde_json::{Map, Value, json};

use super::{LawSummary, StudyKind, StudyReport};
use crate::outfile::{file_name_part, write_output};
use crate::trace::StepRecord;

/// The CSV header of a step file: the [`StepRecord`] fields in order (J in
/// px per motor radian, cond in scaled units).
pub const STEP_CSV_HEADER: &str = "step,t_s,u,v,target_u,target_v,ref_u,ref_v,error_px,dq1,dq2,dq3,q1,q2,q3,j11,j12,j13,j21,j22,j23,cond,kappa,pso_iterations,detect_ms";

/// A study's step file: [`STEP_CSV_HEADER`] plus the simulation-only
/// relative Jacobian error (see `RunResult::jacobian_error`).
pub const STUDY_CSV_HEADER: &str = "step,t_s,u,v,target_u,target_v,ref_u,ref_v,error_px,dq1,dq2,dq3,q1,q2,q3,j11,j12,j13,j21,j22,j23,cond,kappa,pso_iterations,detect_ms,jacobian_error";

/// One CSV line (no newline) for a step record, in [`STEP_CSV_HEADER`] order.
pub fn step_csv_line(r: &StepRecord) -> String {
    let f = [
        r.t_s, r.u, r.v, r.target_u, r.target_v, r.ref_u, r.ref_v, r.error_px, r.dq1, r.dq2, r.dq3,
        r.q1, r.q2, r.q3, r.j11, r.j12, r.j13, r.j21, r.j22, r.j23, r.cond, r.kappa,
    ];
    let mut s = r.step.to_string();
    for v in f {
        let _ = write!(s, ",{v}");
    }
    let _ = write!(s, ",{},{}", r.pso_iterations, r.detect_ms);
    s
}

/// Writes a study run's step records and Jacobian errors as CSV (an error
/// names the path).
pub fn write_step_csv(path: &Path, rows: &[StepRecord], jacobian_error: &[f64]) -> Result<()> {
    let mut text = format!("{STUDY_CSV_HEADER}\n");
    for (i, r) in rows.iter().enumerate() {
        let e = jacobian_error.get(i).copied().unwrap_or(f64::NAN);
        let _ = writeln!(text, "{},{e}", step_csv_line(r));
    }
    write_output(path, text.as_bytes())
}

/// A table cell: `value` as `text` writes it, or "—" when there is none
/// (no run to take it from, e.g. every initialisation refused).
pub fn finite_or_dash(value: f64, text: impl Fn(f64) -> String) -> String {
    if value.is_finite() {
        text(value)
    } else {
        "—".into()
    }
}

fn fmt_stat(mean: f64, sd: f64) -> String {
    finite_or_dash(mean, |mean| format!("{mean:.2} ± {sd:.2}"))
}

/// Mean / max relative Jacobian error, percent.
fn fmt_jerr(s: &LawSummary) -> String {
    finite_or_dash(s.jacobian_error.mean, |mean| {
        format!(
            "{:.0}/{:.0}%",
            100.0 * mean,
            100.0 * s.jacobian_error_max.mean
        )
    })
}

/// The outcomes column: `reached:N joint_limit:M ...`.
pub fn outcomes_text(s: &LawSummary) -> String {
    let outcomes: Vec<String> = s.outcomes.iter().map(|(k, n)| format!("{k}:{n}")).collect();
    outcomes.join(" ")
}

fn row(s: &LawSummary, kind: StudyKind) -> String {
    let outcomes = outcomes_text(s);
    match kind {
        StudyKind::Singular3 => format!(
            "{:<12} {:>5} {:>7.0}% {:>12.3e} {:>18} {:>16} {:>14} {:>12}  {}",
            s.law.paper_name(),
            s.runs,
            100.0 * s.success_rate,
            s.peak_cond,
            fmt_stat(s.max_cond.mean, s.max_cond.sd),
            fmt_stat(s.max_error_jump_px.mean, s.max_error_jump_px.sd),
            fmt_stat(s.steps.mean, s.steps.sd),
            fmt_jerr(s),
            outcomes
        ),
        _ => format!(
            "{:<12} {:>5} {:>7.0}% {:>16} {:>14} {:>18} {:>20} {:>16} {:>12}  {}",
            s.law.paper_name(),
            s.runs,
            100.0 * s.success_rate,
            fmt_stat(s.distance_px.mean, s.distance_px.sd),
            fmt_stat(s.quality.mean, s.quality.sd),
            fmt_stat(s.avg_cond.mean, s.avg_cond.sd),
            fmt_stat(s.max_cond.mean, s.max_cond.sd),
            fmt_stat(s.steps.mean, s.steps.sd),
            fmt_jerr(s),
            outcomes
        ),
    }
}

/// The human table printed on stdout.
pub fn table(report: &StudyReport) -> String {
    let mut out = String::new();
    let kind = report.kind;
    let header = match kind {
        StudyKind::Singular3 => format!(
            "{:<12} {:>5} {:>8} {:>12} {:>18} {:>16} {:>14} {:>12}  outcomes",
            "law",
            "runs",
            "success",
            "peak cond",
            "max cond",
            "error jump px",
            "steps",
            "J err mn/mx"
        ),
        _ => format!(
            "{:<12} {:>5} {:>8} {:>16} {:>14} {:>18} {:>20} {:>16} {:>12}  outcomes",
            "law",
            "runs",
            "success",
            "distance px",
            "quality",
            "avg cond",
            "max cond",
            "steps",
            "J err mn/mx"
        ),
    };
    let _ = writeln!(
        out,
        "study {} — {} runs per law{}, seed {}{}",
        kind.key(),
        report.options.runs,
        if kind == StudyKind::Noise {
            " and level"
        } else {
            ""
        },
        report.options.seed,
        if report.options.geometry_only {
            ", geometry only"
        } else {
            ", full pipeline"
        }
    );
    if kind == StudyKind::Confined {
        let _ = writeln!(
            out,
            "(distance and quality over successful runs, as Table 3; {} draws redrawn for a start outside the channel, the marker out of view or a target unreachable with the tube inside; {} runs without a reachable draw)",
            report.redraws, report.unreachable
        );
    }
    for level in &report.levels {
        let _ = writeln!(out, "\nnoise U(±{} px)", level.noise_px);
        let _ = writeln!(
            out,
            "oracle (Eq. 6 with the plant's true Jacobian, judging only): reached the target in {} of {} draws",
            level.oracle_reached, report.options.runs
        );
        let _ = writeln!(out, "{header}");
        for s in &level.laws {
            let _ = writeln!(out, "{}", row(s, kind));
        }
        for s in &level.laws {
            if let Some(why) = &s.init_refusal {
                let _ = writeln!(
                    out,
                    "  {}: initialisation refused: {why}",
                    s.law.paper_name()
                );
            }
        }
    }
    out
}

fn law_json(s: &LawSummary) -> Value {
    let num = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
    json!({
        "success_rate": num(s.success_rate),
        "avg_cond": num(s.avg_cond.mean),
        "avg_cond_sd": num(s.avg_cond.sd),
        "max_cond": num(s.max_cond.mean),
        "max_cond_sd": num(s.max_cond.sd),
        "peak_cond": num(s.peak_cond),
        "distance_px": num(s.distance_px.mean),
        "distance_px_sd": num(s.distance_px.sd),
        "quality": num(s.quality.mean),
        "quality_sd": num(s.quality.sd),
        "steps": num(s.steps.mean),
        "steps_sd": num(s.steps.sd),
        "max_error_jump_px": num(s.max_error_jump_px.mean),
        "pso_iterations_per_call": num(s.pso_iterations_per_call),
        "jacobian_error": num(s.jacobian_error.mean),
        "jacobian_error_max": num(s.jacobian_error_max.mean),
        "runs": s.runs,
        "outcomes": s.outcomes,
    })
}

fn laws_json(laws: &[LawSummary]) -> Value {
    let mut m = Map::new();
    for s in laws {
        m.insert(s.law.key().to_string(), law_json(s));
    }
    Value::Object(m)
}

/// The one-line JSON object of `--json`.
pub fn json_summary(report: &StudyReport) -> Value {
    let mut v = json!({
        "study": report.kind.key(),
        "runs": report.options.runs,
        "seed": report.options.seed,
        "geometry_only": report.options.geometry_only,
        "laws": laws_json(&report.overall),
        "redraws": report.redraws,
        "unreachable": report.unreachable,
        "oracle_reached": report.oracle_reached,
    });
    if report.kind == StudyKind::Noise
        && let Some(obj) = v.as_object_mut()
    {
        let levels: Vec<Value> = report
            .levels
            .iter()
            .map(|l| json!({"noise_px": l.noise_px, "oracle_reached": l.oracle_reached, "laws": laws_json(&l.laws)}))
            .collect();
        obj.insert("levels".into(), Value::Array(levels));
    }
    v
}

/// `summary.csv`: one row per level and law (an error names the path).
pub fn write_summary_csv(path: &Path, report: &StudyReport) -> Result<()> {
    let mut w = String::new();
    let _ = writeln!(
        w,
        "study,noise_px,law,runs,success_rate,distance_px,distance_px_sd,quality,quality_sd,avg_cond,avg_cond_sd,max_cond,max_cond_sd,peak_cond,steps,steps_sd,max_error_jump_px,pso_iterations_per_call,jacobian_error,jacobian_error_max,oracle_reached"
    );
    for l in &report.levels {
        for s in &l.laws {
            let _ = writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                report.kind.key(),
                l.noise_px,
                s.law.key(),
                s.runs,
                s.success_rate,
                s.distance_px.mean,
                s.distance_px.sd,
                s.quality.mean,
                s.quality.sd,
                s.avg_cond.mean,
                s.avg_cond.sd,
                s.max_cond.mean,
                s.max_cond.sd,
                s.peak_cond,
                s.steps.mean,
                s.steps.sd,
                s.max_error_jump_px.mean,
                s.pso_iterations_per_call,
                s.jacobian_error.mean,
                s.jacobian_error_max.mean,
                l.oracle_reached
            );
        }
    }
    write_output(path, w.as_bytes())
}

/// File name of one run's CSV, made safe with [`file_name_part`] (the law
/// and noise level are data, whatever their source).
pub fn run_file_name(report: &StudyReport, level: usize, run: usize, law: &str) -> String {
    let name = if report.kind == StudyKind::Noise {
        let noise = report.levels.get(level).map_or(0.0, |l| l.noise_px);
        format!("run_noise{noise}_{law}_{run:04}.csv")
    } else {
        format!("run_{law}_{run:04}.csv")
    };
    file_name_part(&name)
}

/// Writes every run's CSV and `summary.csv` into `dir`.
pub fn write_csvs(dir: &Path, report: &StudyReport) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    for r in &report.runs {
        let name = run_file_name(report, r.level, r.run, r.result.law.key());
        write_step_csv(&dir.join(name), &r.result.rows, &r.result.jacobian_error)?;
    }
    write_summary_csv(&dir.join("summary.csv"), report)
}
