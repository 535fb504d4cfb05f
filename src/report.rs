//! Plots (plotters, PNG + SVG) over the shared step rows and study
//! summaries: image-space trajectory with Jacobian ellipses (Figs. 8-9, 12),
//! cond, feature error and motor increments per step, and bar charts with
//! error bars (Figs. 6-7, 13). Functions take `&[StepRecord]` or summary
//! numbers so `ctrvs report RUN.csv --out DIR` can reuse them.
//!
//! Plots are drawn in memory and then written with
//! [`crate::outfile::write_output`], so that a failed write is an ordinary
//! I/O error rather than a plotters backend debug dump.

use std::ffi::OsString;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow};
use opencv::core::{CV_8UC3, Mat, Scalar, Vector};
use opencv::imgcodecs;
use opencv::imgproc;
use opencv::prelude::*;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::outfile::{file_name_part, write_output};
use crate::servo::jacobian::{ellipse, from_row_major};
use crate::study::{LawSummary, StudyKind, StudyReport};
use crate::trace::StepRecord;

const W: u32 = 900;
const H: u32 = 640;
/// One colour per series: the five laws and the studies' oracle each get
/// their own (with four, jo-robust was drawn in MFVS's red).
const LAW_COLOURS: [RGBColor; 6] = [
    RGBColor(214, 39, 40),
    RGBColor(255, 127, 14),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(127, 127, 127),
];

/// The success charts' last series: the share of draws the oracle
/// (Eq. 6 with the plant's true Jacobian, `study::oracle`) finished.
const ORACLE_SERIES: &str = "oracle (true J)";

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("plot: {e}")
}

/// `stem` + `.` + `ext` (unlike `with_extension`, keeps dots in the stem).
fn with_suffix(stem: &Path, ext: &str) -> PathBuf {
    let mut s = OsString::from(stem.as_os_str());
    s.push(".");
    s.push(ext);
    s.into()
}

/// PNG bytes of a `W` x `H` RGB buffer as plotters' bitmap backend draws it.
fn png_bytes(rgb: &[u8]) -> Result<Vec<u8>> {
    let mut image = Mat::new_rows_cols_with_default(H as i32, W as i32, CV_8UC3, Scalar::all(0.0))?;
    image.data_bytes_mut()?.copy_from_slice(rgb);
    let mut bgr = Mat::default();
    imgproc::cvt_color_def(&image, &mut bgr, imgproc::COLOR_RGB2BGR)?;
    let mut out = Vector::<u8>::new();
    anyhow::ensure!(
        imgcodecs::imencode(".png", &bgr, &mut out, &Vector::new())?,
        "OpenCV could not encode a PNG"
    );
    Ok(out.to_vec())
}

/// Draws with `$draw(root)` in memory and writes `$stem.png` and
/// `$stem.svg`.
macro_rules! both {
    ($stem:expr, $draw:expr) => {{
        let stem: &Path = $stem;
        let mut rgb = vec![0u8; (W * H * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, (W, H)).into_drawing_area();
            $draw(&root)?;
            root.present().map_err(err)?;
        }
        write_output(&with_suffix(stem, "png"), &png_bytes(&rgb)?)?;
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (W, H)).into_drawing_area();
            $draw(&root)?;
            root.present().map_err(err)?;
        }
        write_output(&with_suffix(stem, "svg"), svg.as_bytes())?;
        Ok::<usize, anyhow::Error>(2)
    }};
}

fn finite_rows(rows: &[StepRecord]) -> Vec<&StepRecord> {
    rows.iter()
        .filter(|r| r.u.is_finite() && r.v.is_finite())
        .collect()
}

fn draw_trajectory<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    rows: &[StepRecord],
    title: &str,
    target_radius_px: f64,
    image_size: (f64, f64),
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let pts = finite_rows(rows);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(48)
        // v grows downwards on the image: flip the axis so the plot looks
        // like the endoscope view.
        .build_cartesian_2d(0.0..image_size.0, image_size.1..0.0)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("u (px)")
        .y_desc("v (px)")
        .draw()
        .map_err(err)?;
    if let Some(first) = rows.first() {
        let (tu, tv) = (first.target_u, first.target_v);
        chart
            .draw_series(std::iter::once(Circle::new(
                (tu, tv),
                target_radius_px.max(3.0) as i32,
                BLACK.stroke_width(2),
            )))
            .map_err(err)?
            .label("target")
            .legend(|(x, y)| Circle::new((x, y), 4, BLACK.stroke_width(2)));
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(first.u, first.v), (tu, tv)],
                BLACK.mix(0.3),
            )))
            .map_err(err)?;
    }
    chart
        .draw_series(LineSeries::new(
            pts.iter().map(|r| (r.u, r.v)),
            BLUE.stroke_width(2),
        ))
        .map_err(err)?
        .label("marker")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLUE));
    chart
        .draw_series(
            pts.iter()
                .map(|r| Circle::new((r.u, r.v), 2, BLUE.filled())),
        )
        .map_err(err)?;
    // Ellipses at ~8 representative steps, scaled so the largest major axis
    // spans 40 px on the image (their shape, not their size, is the point).
    let every = (pts.len() / 8).max(1);
    let chosen: Vec<&&StepRecord> = pts.iter().step_by(every).collect();
    let max_major = chosen
        .iter()
        .map(|r| ellipse(&from_row_major([r.j11, r.j12, r.j13, r.j21, r.j22, r.j23])).major)
        .filter(|m| m.is_finite())
        .fold(0.0_f64, f64::max);
    if max_major > 0.0 {
        let scale = 40.0 / max_major;
        for r in chosen {
            let e = ellipse(&from_row_major([r.j11, r.j12, r.j13, r.j21, r.j22, r.j23]));
            let (c, s) = (e.angle_rad.cos(), e.angle_rad.sin());
            let outline: Vec<(f64, f64)> = (0..=48)
                .map(|k| {
                    let t = std::f64::consts::TAU * f64::from(k) / 48.0;
                    let (a, b) = (e.major * scale * t.cos(), e.minor * scale * t.sin());
                    (r.u + a * c - b * s, r.v + a * s + b * c)
                })
                .collect();
            chart
                .draw_series(std::iter::once(PathElement::new(outline, RED.mix(0.7))))
                .map_err(err)?;
        }
    }
    if let Some(first) = pts.first() {
        chart
            .draw_series(std::iter::once(TriangleMarker::new(
                (first.u, first.v),
                7,
                RGBColor(255, 140, 0).filled(),
            )))
            .map_err(err)?
            .label("start")
            .legend(|(x, y)| TriangleMarker::new((x, y), 5, RGBColor(255, 140, 0).filled()));
    }
    if let Some(last) = pts.last() {
        chart
            .draw_series(std::iter::once(Cross::new(
                (last.u, last.v),
                6,
                RED.stroke_width(2),
            )))
            .map_err(err)?
            .label("end")
            .legend(|(x, y)| Cross::new((x, y), 4, RED));
    }
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 16))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    Ok(())
}

/// Image-space trajectory with Jacobian ellipses, `stem`.png and `stem`.svg.
pub fn trajectory_plot(
    stem: &Path,
    rows: &[StepRecord],
    title: &str,
    target_radius_px: f64,
    image_size: (f64, f64),
) -> Result<usize> {
    both!(stem, |root: &_| draw_trajectory(
        root,
        rows,
        title,
        target_radius_px,
        image_size
    ))
}

fn draw_series_plot<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    y_desc: &str,
    series: &[(String, Vec<(f64, f64)>)],
    log_y: bool,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let all = series
        .iter()
        .flat_map(|(_, p)| p.iter())
        .filter(|p| p.1.is_finite());
    let (mut x1, mut y0, mut y1) = (1.0_f64, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in all {
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !y0.is_finite() {
        (y0, y1) = (0.0, 1.0);
    }
    if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    let mut builder = ChartBuilder::on(root);
    builder
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(64);
    macro_rules! body {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc("step")
                .y_desc(y_desc)
                .axis_desc_style(("sans-serif", 16))
                .draw()
                .map_err(err)?;
            for (i, (name, pts)) in series.iter().enumerate() {
                let colour = LAW_COLOURS[i % LAW_COLOURS.len()];
                chart
                    .draw_series(LineSeries::new(
                        pts.iter()
                            .copied()
                            .filter(|p| p.1.is_finite() && (!log_y || p.1 > 0.0)),
                        colour.stroke_width(2),
                    ))
                    .map_err(err)?
                    .label(name.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
            }
            chart
                .configure_series_labels()
                .label_font(("sans-serif", 16))
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(err)?;
        }};
    }
    if log_y {
        let lo = y0.max(1e-3);
        let hi = (y1 * 1.5).max(lo * 10.0);
        body!(
            builder
                .build_cartesian_2d(0.0..x1, (lo..hi).log_scale())
                .map_err(err)?
        );
    } else {
        let pad = 0.05 * (y1 - y0);
        body!(
            builder
                .build_cartesian_2d(0.0..x1, (y0 - pad)..(y1 + pad))
                .map_err(err)?
        );
    }
    Ok(())
}

/// Line plot of named per-step series, `stem`.png and `stem`.svg.
pub fn series_plot(
    stem: &Path,
    title: &str,
    y_desc: &str,
    series: &[(String, Vec<(f64, f64)>)],
    log_y: bool,
) -> Result<usize> {
    both!(stem, |root: &_| draw_series_plot(
        root, title, y_desc, series, log_y
    ))
}

fn per_step(rows: &[StepRecord], f: impl Fn(&StepRecord) -> f64) -> Vec<(f64, f64)> {
    rows.iter().map(|r| (r.step as f64, f(r))).collect()
}

/// cond vs step (log scale).
pub fn cond_plot(stem: &Path, rows: &[StepRecord], title: &str) -> Result<usize> {
    series_plot(
        stem,
        title,
        "cond(J)",
        &[("cond".into(), per_step(rows, |r| r.cond))],
        true,
    )
}

/// Feature error |x - x_t| vs step.
pub fn error_plot(stem: &Path, rows: &[StepRecord], title: &str) -> Result<usize> {
    series_plot(
        stem,
        title,
        "feature error (px)",
        &[("error".into(), per_step(rows, |r| r.error_px))],
        false,
    )
}

/// Motor increments dq1..dq3 vs step (rad per step, Fig. 8d).
pub fn increments_plot(stem: &Path, rows: &[StepRecord], title: &str) -> Result<usize> {
    series_plot(
        stem,
        title,
        "motor increment (rad/step)",
        &[
            ("dq1".into(), per_step(rows, |r| r.dq1)),
            ("dq2".into(), per_step(rows, |r| r.dq2)),
            ("dq3".into(), per_step(rows, |r| r.dq3)),
        ],
        false,
    )
}

/// One bar group per category (e.g. noise level), one bar per series (law).
#[derive(Debug, Clone)]
pub struct BarData {
    pub categories: Vec<String>,
    /// (series name, (mean, sd) per category).
    pub series: Vec<(String, Vec<(f64, f64)>)>,
}

fn draw_bars<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    y_desc: &str,
    data: &BarData,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let n_cat = data.categories.len().max(1);
    let n_ser = data.series.len().max(1);
    let top = data
        .series
        .iter()
        .flat_map(|(_, v)| v.iter())
        .map(|(m, s)| m + s.max(0.0))
        .filter(|v| v.is_finite())
        .fold(0.0_f64, f64::max)
        .max(1e-9)
        // Headroom above the tallest bar for the legend in the upper
        // right (up to six series), so it hides no bar.
        * 1.5;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..n_cat as f64, 0.0..top)
        .map_err(err)?;
    let cats = data.categories.clone();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n_cat * 2 + 1)
        .x_label_formatter(&move |x| {
            let i = x.floor() as usize;
            if (x - i as f64 - 0.5).abs() < 0.01 {
                cats.get(i).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .y_desc(y_desc)
        .axis_desc_style(("sans-serif", 16))
        .draw()
        .map_err(err)?;
    let bar_w = 0.8 / n_ser as f64;
    for (si, (name, vals)) in data.series.iter().enumerate() {
        let colour = LAW_COLOURS[si % LAW_COLOURS.len()];
        let x_of = |ci: usize| ci as f64 + 0.1 + bar_w * si as f64;
        chart
            .draw_series(
                vals.iter()
                    .enumerate()
                    .filter(|(_, v)| v.0.is_finite())
                    .map(|(ci, &(m, _))| {
                        Rectangle::new(
                            [(x_of(ci), 0.0), (x_of(ci) + bar_w * 0.9, m)],
                            colour.filled(),
                        )
                    }),
            )
            .map_err(err)?
            .label(name.clone())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], colour.filled()));
        chart
            .draw_series(
                vals.iter()
                    .enumerate()
                    .filter(|(_, v)| v.0.is_finite() && v.1.is_finite())
                    .map(|(ci, &(m, s))| {
                        let xc = x_of(ci) + bar_w * 0.45;
                        ErrorBar::new_vertical(xc, (m - s).max(0.0), m, m + s, BLACK.filled(), 8)
                    }),
            )
            .map_err(err)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 16))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    Ok(())
}

/// Bar chart with error bars (mean ± sd), `stem`.png and `stem`.svg.
pub fn bar_chart(stem: &Path, title: &str, y_desc: &str, data: &BarData) -> Result<usize> {
    both!(stem, |root: &_| draw_bars(root, title, y_desc, data))
}

fn bars_of(report: &StudyReport, pick: impl Fn(&LawSummary) -> (f64, f64)) -> BarData {
    let categories = match report.kind {
        StudyKind::Noise => report
            .levels
            .iter()
            .map(|l| format!("U(±{})", l.noise_px))
            .collect(),
        _ => vec![report.kind.key().to_string()],
    };
    let series = report
        .options
        .laws
        .iter()
        .enumerate()
        .map(|(i, law)| {
            let v = report
                .levels
                .iter()
                .map(|l| l.laws.get(i).map_or((f64::NAN, f64::NAN), &pick))
                .collect();
            (law.paper_name().to_string(), v)
        })
        .collect();
    BarData { categories, series }
}

/// The four per-run plots of one run (trajectory with ellipses, cond, feature
/// error, motor increments) as `DIR/{trajectory,cond,error,increments}_NAME`
/// .png/.svg; for `ctrvs report RUN.csv --out DIR`. `name` is made safe
/// with [`file_name_part`] (it comes from data, e.g. a run log's law column).
/// Returns the file count.
pub fn run_plots(
    dir: &Path,
    name: &str,
    rows: &[StepRecord],
    title: &str,
    target_radius_px: f64,
    image_size: (f64, f64),
) -> Result<usize> {
    create_dir(dir)?;
    let name = file_name_part(name);
    let p = |kind: &str| dir.join(format!("{kind}_{name}"));
    Ok(
        trajectory_plot(&p("trajectory"), rows, title, target_radius_px, image_size)?
            + cond_plot(&p("cond"), rows, title)?
            + error_plot(&p("error"), rows, title)?
            + increments_plot(&p("increments"), rows, title)?,
    )
}

fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create folder {}", dir.display()))
}

/// All plots of a study into `dir`; returns the number of files written.
pub fn study_plots(dir: &Path, report: &StudyReport) -> Result<usize> {
    create_dir(dir)?;
    let mut n = 0;
    let p = |name: &str| -> PathBuf { dir.join(name) };
    n += bar_chart(
        &p("bars_avg_cond"),
        "Average condition number (mean ± sd)",
        "average cond",
        &bars_of(report, |s| (s.avg_cond.mean, s.avg_cond.sd)),
    )?;
    n += bar_chart(
        &p("bars_max_cond"),
        "Maximum condition number (mean ± sd)",
        "maximum cond",
        &bars_of(report, |s| (s.max_cond.mean, s.max_cond.sd)),
    )?;
    n += bar_chart(
        &p("bars_distance"),
        "Distance to the reference trajectory (mean ± sd)",
        "pixels",
        &bars_of(report, |s| (s.distance_px.mean, s.distance_px.sd)),
    )?;
    if report.kind != StudyKind::Noise {
        let mut success = bars_of(report, |s| (s.success_rate, 0.0));
        let runs = report.options.runs.max(1) as f64;
        success.series.push((
            ORACLE_SERIES.to_string(),
            report
                .levels
                .iter()
                .map(|l| (l.oracle_reached as f64 / runs, 0.0))
                .collect(),
        ));
        n += bar_chart(
            &p("bars_success"),
            "Success rate",
            "fraction reached",
            &success,
        )?;
    }
    // A sample run per law: the first run of the highest level.
    let level = report.levels.len().saturating_sub(1);
    let image = (720.0, 576.0);
    for law in &report.options.laws {
        let Some(r) = report
            .runs
            .iter()
            .find(|r| r.level == level && r.run == 0 && r.result.law == *law)
        else {
            continue;
        };
        let rows = &r.result.rows;
        if rows.is_empty() {
            continue;
        }
        let title = format!(
            "{} — {} ({}, {} steps)",
            law.paper_name(),
            report.kind.key(),
            r.result.metrics.outcome.key(),
            rows.len()
        );
        n += run_plots(dir, law.key(), rows, &title, 5.0, image)?;
    }
    Ok(n)
}

/// A sweep's plots: success rate and maximum cond per value and law
/// (`sweep_success`, `sweep_max_cond`, PNG + SVG).
pub fn sweep_plots(dir: &Path, sweep: &crate::study::sweep::SweepReport) -> Result<usize> {
    create_dir(dir)?;
    let categories: Vec<String> = sweep.reports.iter().map(|(v, _)| format!("{v}")).collect();
    let laws: Vec<_> = sweep
        .reports
        .first()
        .map(|(_, r)| r.overall.iter().map(|s| s.law).collect())
        .unwrap_or_default();
    let data = |pick: &dyn Fn(&LawSummary) -> (f64, f64)| BarData {
        categories: categories.clone(),
        series: laws
            .iter()
            .map(|law| {
                let vals = sweep
                    .reports
                    .iter()
                    .map(|(_, r)| {
                        r.overall
                            .iter()
                            .find(|s| s.law == *law)
                            .map_or((f64::NAN, 0.0), pick)
                    })
                    .collect();
                (law.paper_name().to_string(), vals)
            })
            .collect(),
    };
    let mut success = data(&|s| (s.success_rate, 0.0));
    success.series.push((
        ORACLE_SERIES.to_string(),
        sweep
            .reports
            .iter()
            .map(|(_, r)| (r.oracle_reached as f64 / r.draws().max(1) as f64, 0.0))
            .collect(),
    ));
    let mut n = bar_chart(
        &dir.join("sweep_success"),
        &format!("Success rate vs {}", sweep.spec.key),
        "fraction reached",
        &success,
    )?;
    n += bar_chart(
        &dir.join("sweep_max_cond"),
        &format!("Maximum cond (mean ± sd) vs {}", sweep.spec.key),
        "maximum cond",
        &data(&|s| (s.max_cond.mean, s.max_cond.sd)),
    )?;
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::LawName;

    #[test]
    fn every_law_and_the_oracle_get_their_own_colour() {
        let series = LawName::ALL.len() + 1;
        assert!(LAW_COLOURS.len() >= series);
        for (i, a) in LAW_COLOURS[..series].iter().enumerate() {
            assert!(!LAW_COLOURS[..i].contains(a), "colour {i} repeats");
        }
    }
}
