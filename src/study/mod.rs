//! Headless studies of the paper on the mock plant (Sec. VI): noise
//! (Figs. 6-7), confined channel (Figs. 12-13, Table 3) and singular
//! configuration 3 (Figs. 8-9).
//!
//! Every run gets its own seeds derived from `(seed, level, run)` (plant
//! noise and jitter, shared by the laws so they face the same draws) and
//! `(seed, level, run, law)` (the PSO), so the results do not depend on how
//! rayon schedules the runs or on the thread count.

pub mod feasibility;
pub mod oracle;
pub mod output;
pub mod run;
pub mod scenarios;
pub mod sweep;

use std::collections::BTreeMap;

use anyhow::Result;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use crate::config::{Config, LawName};
use crate::servo::metrics::mean_sd;
use run::RunResult;

/// Which study.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StudyKind {
    Noise,
    Confined,
    Singular3,
}

impl StudyKind {
    pub fn key(self) -> &'static str {
        match self {
            StudyKind::Noise => "noise",
            StudyKind::Confined => "confined",
            StudyKind::Singular3 => "singular3",
        }
    }

    pub fn from_key(s: &str) -> Option<Self> {
        [StudyKind::Noise, StudyKind::Confined, StudyKind::Singular3]
            .into_iter()
            .find(|k| k.key() == s)
    }

    /// Table 3 reports distance and quality over successful runs only.
    fn trajectory_over_successes(self) -> bool {
        self == StudyKind::Confined
    }
}

/// How a study is run.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyOptions {
    pub kind: StudyKind,
    pub runs: usize,
    pub seed: u64,
    pub laws: Vec<LawName>,
    /// Observe the projected marker instead of rendering and detecting.
    pub geometry_only: bool,
}

/// SplitMix64 over the parts: a cheap, well-mixed seed per run.
pub fn derive_seed(seed: u64, parts: &[u64]) -> u64 {
    let mut z = seed;
    for p in parts {
        z = splitmix(z ^ splitmix(p.wrapping_add(0x632B_E59B_D9B4_E019)));
    }
    z
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// mean and sd, as a pair that serialises as `{"mean": .., "sd": ..}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stat {
    pub mean: f64,
    pub sd: f64,
}

impl Stat {
    fn of(values: impl IntoIterator<Item = f64>) -> Self {
        let (mean, sd) = mean_sd(values);
        Self { mean, sd }
    }
}

/// One law's numbers in one study (or noise level).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LawSummary {
    #[serde(skip)]
    pub law: LawName,
    pub runs: usize,
    pub success_rate: f64,
    /// Mean distance to the reference trajectory (over successful runs in
    /// the confined study, over all runs otherwise).
    pub distance_px: Stat,
    /// Eq. 28 (same population as `distance_px`).
    pub quality: Stat,
    /// Per-run average cond, over all runs.
    pub avg_cond: Stat,
    /// Per-run maximum cond, over all runs.
    pub max_cond: Stat,
    pub steps: Stat,
    /// Largest feature-error increase between two steps (Fig. 8c).
    pub max_error_jump_px: Stat,
    /// Peak cond over all runs.
    pub peak_cond: f64,
    /// Per-run mean and per-run maximum of the relative Jacobian error
    /// (estimate vs the plant's true Jacobian, scaled units; steps without
    /// a view left out).
    pub jacobian_error: Stat,
    pub jacobian_error_max: Stat,
    /// Mean PSO iterations per PSO call (0 when it never ran).
    pub pso_iterations_per_call: f64,
    /// Outcome counts by key (`reached`, `joint_limit`, ...).
    pub outcomes: BTreeMap<String, usize>,
    /// The first initialisation refusal, if any run could not start.
    pub init_refusal: Option<String>,
}

impl LawSummary {
    pub fn of(law: LawName, runs: &[&RunResult], successes_only: bool) -> Self {
        let n = runs.len();
        let ok = runs.iter().filter(|r| r.metrics.outcome.reached()).count();
        let traj: Vec<&&RunResult> = runs
            .iter()
            .filter(|r| !successes_only || r.metrics.outcome.reached())
            .collect();
        let mut outcomes = BTreeMap::new();
        for r in runs {
            *outcomes
                .entry(r.metrics.outcome.key().to_string())
                .or_insert(0) += 1;
        }
        let (calls, iters) = runs
            .iter()
            .flat_map(|r| r.rows.iter())
            .filter(|row| row.pso_iterations > 0)
            .fold((0usize, 0usize), |(c, i), row| {
                (c + 1, i + row.pso_iterations)
            });
        Self {
            law,
            runs: n,
            success_rate: if n == 0 {
                f64::NAN
            } else {
                ok as f64 / n as f64
            },
            distance_px: Stat::of(traj.iter().map(|r| r.metrics.distance_px)),
            quality: Stat::of(traj.iter().map(|r| r.metrics.quality)),
            avg_cond: Stat::of(runs.iter().map(|r| r.metrics.avg_cond)),
            max_cond: Stat::of(runs.iter().map(|r| r.metrics.max_cond)),
            steps: Stat::of(runs.iter().map(|r| r.metrics.steps as f64)),
            max_error_jump_px: Stat::of(runs.iter().map(|r| r.metrics.max_error_jump_px)),
            peak_cond: runs
                .iter()
                .map(|r| r.metrics.max_cond)
                .fold(f64::NAN, f64::max),
            jacobian_error: Stat::of(runs.iter().map(|r| finite_stats(&r.jacobian_error).0)),
            jacobian_error_max: Stat::of(runs.iter().map(|r| finite_stats(&r.jacobian_error).1)),
            pso_iterations_per_call: if calls == 0 {
                0.0
            } else {
                iters as f64 / calls as f64
            },
            outcomes,
            init_refusal: runs
                .iter()
                .find_map(|r| r.init.as_ref().err().map(ToString::to_string)),
        }
    }
}

/// Mean and maximum of the finite values (NaN, NaN when there are none).
fn finite_stats(values: &[f64]) -> (f64, f64) {
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if finite.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mean = finite.iter().sum::<f64>() / finite.len() as f64;
    (mean, finite.iter().copied().fold(f64::NAN, f64::max))
}

/// One run of a study, with where it belongs.
#[derive(Debug, Clone)]
pub struct StudyRun {
    /// Index into [`StudyReport::levels`].
    pub level: usize,
    pub run: usize,
    pub result: RunResult,
}

/// The summaries of one noise level (or the single level of the other studies).
#[derive(Debug, Clone, PartialEq)]
pub struct LevelSummary {
    /// Detection noise U(+-e), pixels.
    pub noise_px: f64,
    pub laws: Vec<LawSummary>,
    /// Draws at this level that Eq. 6 with the plant's true Jacobian
    /// finishes ([`oracle`]): where the reference's way is open.
    pub oracle_reached: usize,
}

/// Everything a study produced.
#[derive(Debug, Clone)]
pub struct StudyReport {
    pub kind: StudyKind,
    pub options: StudyOptions,
    pub levels: Vec<LevelSummary>,
    /// Pooled over levels, per law (equal to `levels[0]` for single-level studies).
    pub overall: Vec<LawSummary>,
    pub runs: Vec<StudyRun>,
    /// Confined study: draws rejected because the start was in a wall, the
    /// marker out of view or the target unreachable with the tube inside
    /// the channel (see [`feasibility`]).
    pub redraws: usize,
    /// Runs for which no acceptable draw was found within `max_draws`
    /// (they still run, and are counted here).
    pub unreachable: usize,
    /// Draws, over all levels, that Eq. 6 with the plant's true Jacobian
    /// finishes ([`oracle`]).
    pub oracle_reached: usize,
}

impl StudyReport {
    /// Draws over all levels: one per (level, run), shared by the laws.
    pub fn draws(&self) -> usize {
        self.options.runs * self.levels.len()
    }
}

/// The config of run `run` at level `level`, and how its draw went
/// (confined study; a default `Draw` for the others).
pub fn run_config(
    base: &Config,
    opts: &StudyOptions,
    level: usize,
    run: usize,
) -> (Config, scenarios::Draw) {
    let plant_seed = derive_seed(opts.seed, &[level as u64, run as u64]);
    let fixed = scenarios::Draw {
        redraws: 0,
        reachable: true,
    };
    match opts.kind {
        StudyKind::Noise => {
            let noise = levels(opts.kind, base).get(level).copied().unwrap_or(0.0);
            (scenarios::noise_config(base, noise, plant_seed), fixed)
        }
        StudyKind::Confined => {
            let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(plant_seed, &[1]));
            scenarios::confined_config(base, plant_seed, &mut rng)
        }
        StudyKind::Singular3 => {
            let mut c = scenarios::singular3_config(base);
            c.plant.seed = plant_seed;
            (c, fixed)
        }
    }
}

/// Noise levels of a study (`[study.noise] levels_px`; one level for the
/// other studies, their `[study.*] noise_px`).
pub fn levels(kind: StudyKind, base: &Config) -> Vec<f64> {
    match kind {
        StudyKind::Noise => base.study.noise.levels_px.clone(),
        StudyKind::Confined => vec![base.study.confined.noise_px],
        StudyKind::Singular3 => vec![base.study.singular3.noise_px],
    }
}

/// Runs a study; `on_run_done` is called once per finished run (from any
/// thread) for a progress display.
pub fn run_study(
    base: &Config,
    opts: &StudyOptions,
    on_run_done: &(dyn Fn() + Sync),
) -> Result<StudyReport> {
    let noise_levels = levels(opts.kind, base);
    // One config per (level, run), shared by the laws (the draws, with
    // their feasibility search, are made once).
    let slots: Vec<(usize, usize)> = (0..noise_levels.len())
        .flat_map(|l| (0..opts.runs).map(move |r| (l, r)))
        .collect();
    let configs: Vec<(Config, scenarios::Draw)> = slots
        .par_iter()
        .map(|&(level, run)| run_config(base, opts, level, run))
        .collect();
    let redraws = configs.iter().map(|(_, d)| d.redraws).sum();
    let unreachable = configs.iter().filter(|(_, d)| !d.reachable).count();
    // The oracle, once per draw (judging only; see `oracle`).
    let oracle_reached: Vec<bool> = configs
        .par_iter()
        .map(|(config, _)| Ok(oracle::run_oracle(config)?.reached()))
        .collect::<Result<_>>()?;
    let jobs: Vec<(usize, LawName)> = (0..slots.len())
        .flat_map(|i| opts.laws.iter().map(move |&law| (i, law)))
        .collect();
    let results: Vec<Result<StudyRun>> = jobs
        .par_iter()
        .map(|&(slot, law)| {
            let (level, run) = slots[slot];
            let config = &configs[slot].0;
            let law_index = LawName::ALL.iter().position(|l| *l == law).unwrap_or(0) as u64;
            let rng_seed = derive_seed(opts.seed, &[level as u64, run as u64, 100 + law_index]);
            let result = if opts.geometry_only {
                run::run_geometry(config, law, rng_seed)
            } else {
                run::run_full_pipeline(config, law, rng_seed)
            }?;
            on_run_done();
            Ok(StudyRun { level, run, result })
        })
        .collect();
    let runs = results.into_iter().collect::<Result<Vec<_>>>()?;
    let over = opts.kind.trajectory_over_successes();
    let summarise = |filter: &dyn Fn(&StudyRun) -> bool| -> Vec<LawSummary> {
        opts.laws
            .iter()
            .map(|&law| {
                let rs: Vec<&RunResult> = runs
                    .iter()
                    .filter(|r| r.result.law == law && filter(r))
                    .map(|r| &r.result)
                    .collect();
                LawSummary::of(law, &rs, over)
            })
            .collect()
    };
    let levels = noise_levels
        .iter()
        .enumerate()
        .map(|(i, &noise_px)| LevelSummary {
            noise_px,
            laws: summarise(&|r: &StudyRun| r.level == i),
            oracle_reached: (0..slots.len())
                .filter(|&k| slots[k].0 == i && oracle_reached[k])
                .count(),
        })
        .collect();
    let overall = summarise(&|_| true);
    Ok(StudyReport {
        kind: opts.kind,
        options: opts.clone(),
        levels,
        overall,
        runs,
        redraws,
        unreachable,
        oracle_reached: oracle_reached.iter().filter(|&&s| s).count(),
    })
}
