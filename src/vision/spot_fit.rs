//! Reproducible fit of the spot score's two stages ([`super::spot`]) on
//! labelled folders (the tune photographs of the real-photograph corpus),
//! run by `CTRVS_FIT_DIR=/tmp/corpus-fit/tune:/tmp/corpus-fit-natural/tune
//! CTRVS_FIT_SYNTHETIC=3000 CTRVS_FIT_OUT=src/vision cargo test --release --test it
//! vision_eval::fit_spot_score -- --ignored --nocapture`: it prints the
//! stage-1 constants that `spot/model.rs` holds and writes the two forests
//! (`spot_stage1.forest`, `spot_stage2.forest`).
//!
//! Stage 1: every local maximum of C is a sample, positive when it lies
//! within 8 px of the labelled centre (a maximum on a clipped core may sit
//! off-centre; the region fixes that); a logistic model is fitted on them.
//! The stage-1 forest: the samples of each frame's [`rerank_shortlist`]
//! under that model ([`RERANK_PARAMS`]). Stage 2: the [`STAGE2_KEEP`] best
//! of stage 1 per frame (under the new stage-1 models), positive when the
//! region found at full resolution is within the evaluation's tolerance;
//! a boosted forest ([`super::boost`], default [`FitParams`]) is fitted on
//! them.

use std::path::PathBuf;

use anyhow::Result;
use opencv::core::Rect;
use opencv::prelude::*;

use super::IntensityGradient;
use super::boost::{FitParams, Forest};
use super::candidates::Weights;
use super::dataset::{self, Sample, labelled_dir};
use super::frame::to_bgr8;
use super::spot::{
    Model, Models, Peak, STAGE1, STAGE1_MODEL, STAGE2_FOREST, STAGE2_KEEP, SpotSearch,
    fit_logistic, model_source, rerank_shortlist,
};
use crate::config::Config;

/// Ridge of the logistic fits and their iterations.
const L2: f64 = 1e-3;
const ITERS: usize = 3000;
/// Seed of the synthetic frames added to the fit: not the evaluation's
/// (`--eval synthetic --seed 1`).
pub const SYNTHETIC_SEED: u64 = 99;
/// The stage-1 forest: fewer, faster-learning trees than stage 2's, as it
/// runs on up to [`super::spot::STAGE1_RERANK`] peaks per frame (chosen on
/// the validation folder, docs/vision.md).
pub const RERANK_PARAMS: FitParams = FitParams {
    rounds: 100,
    learning_rate: 0.1,
    l2: 1.0,
    min_child_hessian: 5.0,
    bins: 64,
};

/// What a fit produces: the Rust source of the stage-1 constants (with a
/// one-line summary of the samples) and the two forests, whose
/// [`Forest::to_text`] belong in `src/vision/spot_stage1.forest` and
/// `src/vision/spot_stage2.forest`.
pub struct Fitted {
    pub stage1_source: String,
    pub rerank: Forest,
    pub forest: Forest,
}

/// Fits both stages on the labelled folders `dirs` (images + labels.csv
/// each, in turn) and `synthetic` frames of the renderer (seed
/// [`SYNTHETIC_SEED`]).
pub fn fit_dirs(dirs: &[PathBuf], synthetic: u64, config: &Config) -> Result<Fitted> {
    let samples = || -> Result<Box<dyn Iterator<Item = Result<Sample>>>> {
        let mut real: Box<dyn Iterator<Item = Result<Sample>>> = Box::new(std::iter::empty());
        for dir in dirs {
            real = Box::new(real.chain(labelled_dir(dir)?));
        }
        Ok(Box::new(real.chain(dataset::synthetic(
            config,
            synthetic,
            SYNTHETIC_SEED,
        ))))
    };
    let config = &config.detector;
    let weights = Weights::new(config.lambda, config.mu, config.intensity_threshold);
    let contrast = config.spot_contrast.round().clamp(1.0, 255.0) as i16;
    let mut search = SpotSearch::default();
    // Each frame's peaks with their labels, for the stage-1 forest.
    let mut frames: Vec<(Vec<Peak>, Vec<bool>)> = Vec::new();
    for sample in samples()? {
        let sample = sample?;
        let Some(bgr) = to_bgr8(&sample.image)? else {
            continue;
        };
        let full = Rect::new(0, 0, bgr.cols(), bgr.rows());
        if !search.prepare(&bgr, full, &weights)? {
            continue;
        }
        let peaks = search.peaks(full, contrast, &STAGE1_MODEL);
        let near = peaks
            .iter()
            .map(|peak| {
                let (u, v) = (2.0 * f64::from(peak.x) + 0.5, 2.0 * f64::from(peak.y) + 0.5);
                sample
                    .truth
                    .pixel
                    .is_some_and(|(tu, tv)| sample.truth.present && (u - tu).hypot(v - tv) <= 8.0)
            })
            .collect();
        frames.push((peaks, near));
    }
    let (x1, y1): (Vec<[f64; STAGE1]>, Vec<bool>) = frames
        .iter()
        .flat_map(|(peaks, near)| peaks.iter().map(|p| p.features).zip(near.iter().copied()))
        .unzip();
    let m1: Model<STAGE1> = fit_logistic(&x1, &y1, L2, ITERS);
    // Stage 2 skips peaks below the 1st percentile of the spots' stage-1
    // scores (most of the cost of a frame is stage 2).
    let mut pos: Vec<f64> = x1
        .iter()
        .zip(&y1)
        .filter(|(_, t)| **t)
        .map(|(x, _)| m1.logit(x))
        .collect();
    pos.sort_by(f64::total_cmp);
    let floor = pos
        .get(pos.len() / 100)
        .copied()
        .unwrap_or(f64::NEG_INFINITY);
    let (mut xr, mut yr): (Vec<Vec<f64>>, Vec<bool>) = (Vec::new(), Vec::new());
    for (peaks, near) in &mut frames {
        for peak in peaks.iter_mut() {
            peak.logit = m1.logit(&peak.features);
        }
        for i in rerank_shortlist(peaks, floor) {
            xr.push(peaks[i].features.to_vec());
            yr.push(near[i]);
        }
    }
    drop(frames);
    let rerank = Forest::fit(&xr, &yr, &RERANK_PARAMS);
    let models = Models {
        stage1: &m1,
        rerank: &rerank,
        stage2: &STAGE2_FOREST,
        floor,
    };
    let mut det = IntensityGradient::new(config);
    let (mut x2, mut y2): (Vec<Vec<f64>>, Vec<bool>) = (Vec::new(), Vec::new());
    for sample in samples()? {
        let sample = sample?;
        let Some(bgr) = to_bgr8(&sample.image)? else {
            continue;
        };
        let full = Rect::new(0, 0, bgr.cols(), bgr.rows());
        let found = det.candidates(&bgr, full, Some(&models))?;
        for s in found.into_iter().take(STAGE2_KEEP) {
            let region = det.localise(&bgr, &s.candidate)?;
            let ok = match (region, sample.truth.pixel) {
                (Some(r), Some((tu, tv))) if sample.truth.present => {
                    (r.u - tu).hypot(r.v - tv) <= sample.truth.tolerance_px()
                }
                _ => false,
            };
            x2.push(s.candidate.features.to_vec());
            y2.push(ok);
        }
    }
    let forest = Forest::fit(&x2, &y2, &FitParams::default());
    let count = |y: &[bool]| y.iter().filter(|&&t| t).count();
    let stage1_source = format!(
        "// stage 1: {} samples, {} positive; its forest: {} samples, {} positive; stage 2: {} samples, {} positive\n/// Stage-1 model, fitted on the tune corpus ([`crate::vision::spot_fit`]).\n{}/// Stage 2 skips peaks scoring below this in stage 1 (the 1st percentile\n/// of the spots' stage-1 scores in the fit).\npub const STAGE1_FLOOR: f64 = {floor:.4};\n",
        x1.len(),
        count(&y1),
        xr.len(),
        count(&yr),
        x2.len(),
        count(&y2),
        model_source("STAGE1_MODEL", &m1),
    );
    Ok(Fitted {
        stage1_source,
        rerank,
        forest,
    })
}
