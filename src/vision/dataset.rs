//! Labelled frame sets and the success/time evaluation of Table 1.
//!
//! Two sources: a folder with images and `labels.csv` (`file,u,v`, empty u,v
//! = no marker, as written by `ctrvs render`), and a seeded synthetic set with
//! hard cases. Frames are produced one at a time (2000 frames of 720x576 do
//! not fit comfortably in memory) and every method sees each frame once.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use opencv::core::Mat;
use opencv::imgcodecs;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{Detector, Marker};
use crate::config::Config;
use crate::sim::scenes::random_view;
use crate::sim::{RenderStyle, Renderer};

/// What is known about one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// The marker's centre, when there is a marker (may be just off-image).
    pub pixel: Option<(f64, f64)>,
    /// The centre is in the image: a detector must find it.
    pub present: bool,
    /// Spot radius when known, pixels.
    pub radius_px: Option<f64>,
}

impl Truth {
    /// Largest centroid error that counts as found: max(5 px, radius / 2).
    pub fn tolerance_px(&self) -> f64 {
        self.radius_px.map_or(5.0, |r| (0.5 * r).max(5.0))
    }

    /// Success: the marker found within tolerance, or correctly no marker.
    /// A spot whose centre is off-image but which reaches into the image may
    /// be reported (within tolerance of its true centre) or not.
    pub fn judge(&self, found: Option<&Marker>) -> bool {
        let near = |m: &Marker| {
            self.pixel
                .is_some_and(|(u, v)| (m.u - u).hypot(m.v - v) <= self.tolerance_px())
        };
        match found {
            None => !self.present,
            Some(m) => near(m),
        }
    }
}

/// One labelled frame.
pub struct Sample {
    pub name: String,
    pub image: Mat,
    pub truth: Truth,
}

/// Reads `dir/labels.csv` and yields its images one by one.
pub fn labelled_dir(dir: &Path) -> Result<impl Iterator<Item = Result<Sample>> + use<>> {
    let labels = dir.join("labels.csv");
    let text = std::fs::read_to_string(&labels)
        .with_context(|| format!("cannot read {}", labels.display()))?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || (i == 0 && line.starts_with("file")) {
            continue;
        }
        rows.push(parse_label(line).with_context(|| format!("{}:{}", labels.display(), i + 1))?);
    }
    if rows.is_empty() {
        bail!("{}: no labelled frames", labels.display());
    }
    let dir = dir.to_path_buf();
    Ok(rows.into_iter().map(move |(file, pixel)| {
        let path: PathBuf = dir.join(&file);
        let image = imgcodecs::imread(&path, imgcodecs::IMREAD_UNCHANGED)?;
        if opencv::prelude::MatTraitConst::empty(&image) {
            bail!("{}: not a readable image", path.display());
        }
        Ok(Sample {
            name: file,
            image,
            truth: Truth {
                pixel,
                present: pixel.is_some(),
                radius_px: None,
            },
        })
    }))
}

/// One `file,u,v` row; empty u and v mean no marker.
fn parse_label(line: &str) -> Result<(String, Option<(f64, f64)>)> {
    let fields: Vec<&str> = line.split(',').map(str::trim).collect();
    let [file, u, v] = fields[..] else {
        bail!("expected `file,u,v`, got {line:?}");
    };
    if file.is_empty() {
        bail!("empty file name");
    }
    let pixel = match (u, v) {
        ("", "") => None,
        (u, v) => {
            let u: f64 = u.parse().with_context(|| format!("bad u {u:?}"))?;
            let v: f64 = v.parse().with_context(|| format!("bad v {v:?}"))?;
            Some((u, v))
        }
    };
    Ok((file.to_string(), pixel))
}

/// The hard cases of the synthetic set, one renderer each, used in turn.
pub fn hard_styles() -> Vec<(&'static str, RenderStyle)> {
    let d = RenderStyle::default();
    vec![
        ("default", d.clone()),
        (
            "reddish",
            RenderStyle {
                redness: 0.6,
                ..d.clone()
            },
        ),
        (
            "highlights",
            RenderStyle {
                highlights: 16,
                highlight_max_radius_px: 7.0,
                ..d.clone()
            },
        ),
        (
            "blur",
            RenderStyle {
                blur_px: 2.5,
                noise_sigma: 6.0,
                ..d.clone()
            },
        ),
        (
            "reddish-glare-blur",
            RenderStyle {
                redness: 0.4,
                highlights: 10,
                blur_px: 2.0,
                ..d.clone()
            },
        ),
        (
            "dim",
            RenderStyle {
                spot_gain: 0.85,
                highlights: 8,
                ..d
            },
        ),
    ]
}

/// Fraction of frames without a spot in the image (issue 3: about 10%).
const NO_SPOT: f64 = 0.10;
/// Random views drawn at most to meet the wanted in/out-of-view state.
const MAX_DRAWS: usize = 64;

/// The seeded synthetic set: random views of the default plant (90% with the
/// spot in the image) rendered with the [`hard_styles`] in turn, highlights
/// moved every frame.
pub fn synthetic(config: &Config, n: u64, seed: u64) -> impl Iterator<Item = Result<Sample>> {
    let (w, h) = (config.camera.width, config.camera.height);
    let mut renderers: Vec<(&str, Renderer)> = hard_styles()
        .into_iter()
        .enumerate()
        .map(|(i, (name, style))| {
            (
                name,
                Renderer::new(w, h, seed.wrapping_add(i as u64), style),
            )
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let config = config.clone();
    (0..n).map(move |i| {
        // Random plant views leave the spot out of view about a third of the
        // time; draw until the view matches the wanted state. Out-of-view
        // views include spots whose centre is just off-image.
        let want_spot = !rng.random_bool(NO_SPOT);
        let mut view = random_view(&config, &mut rng);
        for _ in 0..MAX_DRAWS {
            if view.visible == want_spot {
                break;
            }
            view = random_view(&config, &mut rng);
        }
        let k = (i as usize) % renderers.len();
        let (style, renderer) = &mut renderers[k];
        renderer.scatter_highlights(seed ^ i.wrapping_mul(0x2545_f491_4f6c_dd1d));
        let (image, t) = renderer.render(&view, i)?;
        // A spot whose centre is off-image still shows when it reaches in.
        let reach = t.radius_px + 3.0;
        let reaches_in = view.pixel.is_some_and(|(u, v)| {
            u > -reach && v > -reach && u < f64::from(w) + reach && v < f64::from(h) + reach
        });
        Ok(Sample {
            name: format!("synthetic_{i:05}_{style}"),
            image,
            truth: Truth {
                pixel: if reaches_in { view.pixel } else { None },
                present: t.visible,
                radius_px: Some(t.radius_px),
            },
        })
    })
}

/// Success and time of one method over a set.
#[derive(Debug, Clone, Default)]
pub struct MethodResult {
    pub method: String,
    pub n: usize,
    pub successes: usize,
    /// Frames the detector returned an error for (counted as failures).
    pub errors: usize,
    pub times_ms: Vec<f64>,
}

impl MethodResult {
    pub fn success_pct(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            100.0 * self.successes as f64 / self.n as f64
        }
    }

    /// Median and 95th percentile of the per-frame time, ms.
    pub fn median_p95_ms(&self) -> (f64, f64) {
        let mut t = self.times_ms.clone();
        t.sort_by(f64::total_cmp);
        let at = |q: f64| {
            if t.is_empty() {
                0.0
            } else {
                t[((t.len() - 1) as f64 * q).round() as usize]
            }
        };
        (at(0.5), at(0.95))
    }
}

/// What happened on one frame for one method (for overlays of failures).
pub struct Outcome<'a> {
    pub method: usize,
    pub sample: &'a Sample,
    pub found: Option<&'a Marker>,
    pub success: bool,
}

/// Runs every detector on every sample, timing each call; `on_frame` sees
/// each outcome (e.g. to write overlays of failures).
pub fn evaluate(
    samples: impl Iterator<Item = Result<Sample>>,
    detectors: &mut [Box<dyn Detector + Send>],
    mut on_frame: impl FnMut(&Outcome) -> Result<()>,
) -> Result<Vec<MethodResult>> {
    let mut results: Vec<MethodResult> = detectors
        .iter()
        .map(|d| MethodResult {
            method: d.name().to_string(),
            ..MethodResult::default()
        })
        .collect();
    for sample in samples {
        let sample = sample?;
        for (k, det) in detectors.iter_mut().enumerate() {
            let start = Instant::now();
            let found = det.detect(&sample.image);
            let ms = start.elapsed().as_secs_f64() * 1e3;
            let r = &mut results[k];
            r.n += 1;
            r.times_ms.push(ms);
            let (found, success) = match found {
                Ok(f) => {
                    let ok = sample.truth.judge(f.as_ref());
                    (f, ok)
                }
                Err(_) => {
                    r.errors += 1;
                    (None, false)
                }
            };
            r.successes += usize::from(success);
            on_frame(&Outcome {
                method: k,
                sample: &sample,
                found: found.as_ref(),
                success,
            })?;
        }
    }
    Ok(results)
}
