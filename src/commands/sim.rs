//! `ctrvs sim --study noise|confined|singular3`: the paper's simulation
//! studies, headless, on the mock rig through the same traits and servo code
//! as the console.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::EXIT_BAD_INPUT;
use crate::config::{Config, LawName};
use crate::hw::camera::silence_opencv_logs;
use crate::outfile::prepare_out_dir;
use crate::study::sweep::{SweepReport, SweepSpec, parse_sweep, with_value};
use crate::study::{StudyKind, StudyOptions, levels, output, run_study, sweep};

/// Arguments of `ctrvs sim`.
#[derive(Debug, Clone, Args)]
#[command(
    after_help = "Each draw is also run once by an oracle (judging only): Eq. 6 with the plant's true Jacobian. \
Where it fails, the reference's way to the target is blocked, whatever the law. See docs/servo.md."
)]
pub struct SimArgs {
    /// Which study: noise (Figs. 6-7), confined (Figs. 12-13, Table 3), singular3 (Figs. 8-9).
    #[arg(long, value_parser = parse_study)]
    pub study: StudyKind,
    /// Runs per law (and per noise level in the noise study).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub runs: u32,
    /// Seed of every random draw of the study.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write one CSV per run, summary.csv and the plots (PNG + SVG) here.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print the summary as one JSON object on the last line.
    #[arg(long)]
    pub json: bool,
    /// Observe the projected marker plus noise instead of rendering frames
    /// and running the detector.
    #[arg(long)]
    pub geometry_only: bool,
    /// Laws to run, comma-separated: mfvs,gp,jo-cn,jo-cnd,jo-robust.
    #[arg(long, value_delimiter = ',', value_parser = parse_law, default_value = "mfvs,gp,jo-cn,jo-cnd,jo-robust")]
    pub laws: Vec<LawName>,
    /// Sensitivity sweep: run the study once per value of one numeric
    /// config key, e.g. servo.kappa_min=0,0.1,0.2 or
    /// study.confined.contact.breakaway[0]=0.8,1,1.2 (one summary row per
    /// value and law, sweep.csv and plots with --out).
    #[arg(long, value_name = "KEY=V1,V2,...", value_parser = parse_sweep)]
    pub sweep: Option<SweepSpec>,
}

fn parse_study(s: &str) -> Result<StudyKind, String> {
    StudyKind::from_key(s)
        .ok_or_else(|| format!("unknown study '{s}' (expected noise, confined or singular3)"))
}

fn parse_law(s: &str) -> Result<LawName, String> {
    LawName::from_key(s)
        .ok_or_else(|| format!("unknown law '{s}' (expected mfvs, gp, jo-cn, jo-cnd or jo-robust)"))
}

/// Runs the study and prints/writes its results. An unusable `--out` is
/// refused (exit 2) before the study runs, not after.
pub fn run(config: &Config, args: &SimArgs) -> ExitCode {
    silence_opencv_logs();
    if let Some(dir) = &args.out
        && let Err(e) = prepare_out_dir(dir)
    {
        crate::stdio::errln!("ctrvs sim: --out {e}");
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    // A sweep's configs are all built (and validated) before any study
    // runs; a value out of its key's range is bad input, like a bad flag.
    let configs = match sweep_configs(config, args) {
        Ok(c) => c,
        Err(e) => {
            crate::stdio::errln!("ctrvs sim: --sweep {e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    match run_inner(args, &configs) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            crate::stdio::errln!("ctrvs sim: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The config of each swept value, or the one config without `--sweep`.
fn sweep_configs(config: &Config, args: &SimArgs) -> Result<Vec<(f64, Config)>, String> {
    match &args.sweep {
        Some(spec) => spec
            .values
            .iter()
            .map(|&v| with_value(config, spec, v).map(|c| (v, c)))
            .collect(),
        None => Ok(vec![(f64::NAN, config.clone())]),
    }
}

/// Runs the study on each of `configs` ([`sweep_configs`]: one per swept
/// value, or the one config without `--sweep`).
fn run_inner(args: &SimArgs, configs: &[(f64, Config)]) -> anyhow::Result<()> {
    let mut laws = Vec::new();
    for l in &args.laws {
        if !laws.contains(l) {
            laws.push(*l);
        }
    }
    let opts = StudyOptions {
        kind: args.study,
        runs: args.runs as usize,
        seed: args.seed,
        laws,
        geometry_only: args.geometry_only,
    };
    let total = configs
        .iter()
        .map(|(_, c)| (opts.runs * opts.laws.len() * levels(opts.kind, c).len()) as u64)
        .sum();
    let bar = if std::io::stderr().is_terminal() {
        let b = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
        if let Ok(style) =
            ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} runs ({eta})")
        {
            b.set_style(style.progress_chars("=> "));
        }
        b.set_prefix(format!("sim {}", opts.kind.key()));
        b
    } else {
        ProgressBar::hidden()
    };
    if let Some(spec) = &args.sweep {
        let mut reports = Vec::new();
        for (v, c) in configs {
            reports.push((*v, run_study(c, &opts, &|| bar.inc(1))?));
        }
        bar.finish_and_clear();
        let sw = SweepReport {
            spec: spec.clone(),
            reports,
        };
        crate::stdio::out!("{}", sweep::table(&sw));
        if let Some(dir) = &args.out {
            crate::outfile::write_output(&dir.join("sweep.csv"), sweep::csv(&sw).as_bytes())?;
            let plots = crate::report::sweep_plots(dir, &sw)?;
            crate::stdio::outln!("\nwrote sweep.csv and {plots} plots to {}", dir.display());
        }
        if args.json {
            crate::stdio::outln!("{}", sweep::json_summary(&sw));
        }
        return Ok(());
    }
    let [(_, config)] = configs else {
        anyhow::bail!("without --sweep there is one config, not {}", configs.len());
    };
    let report = run_study(config, &opts, &|| bar.inc(1))?;
    bar.finish_and_clear();
    crate::stdio::out!("{}", output::table(&report));
    if let Some(dir) = &args.out {
        output::write_csvs(dir, &report)?;
        let plots = crate::report::study_plots(dir, &report)?;
        crate::stdio::outln!(
            "\nwrote {} run CSVs, summary.csv and {} plots to {}",
            report.runs.len(),
            plots,
            dir.display()
        );
    }
    if args.json {
        crate::stdio::outln!("{}", output::json_summary(&report));
    }
    Ok(())
}
