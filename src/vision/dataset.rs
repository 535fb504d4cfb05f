//! Labelled frame sets and the success/time evaluation of Table 1.
//!
//! Two sources: a folder with images and `labels.csv` (`file,u,v`, empty u,v
//! = no marker, as written by `ctrvs render`), and a seeded synthetic set with
//! hard cases. Frames are produced one at a time (2000 frames of 720x576 do
//! not fit comfortably in memory) and every method sees each frame once.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Result, anyhow, bail};
use opencv::core::Mat;
use opencv::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{Detector, Marker};
use crate::config::Config;
use crate::image_file::read_image;
use crate::sim::scenes::random_view;
use crate::sim::{RenderStyle, Renderer};
use crate::textfile::{DATA_MAX_BYTES, read_bounded};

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
        self.verdict(found).is_success()
    }

    /// What kind of success or failure `found` is on this frame.
    pub fn verdict(&self, found: Option<&Marker>) -> Verdict {
        let near = |m: &Marker| {
            self.pixel
                .is_some_and(|(u, v)| (m.u - u).hypot(m.v - v) <= self.tolerance_px())
        };
        match found {
            None if self.present => Verdict::Miss,
            None => Verdict::TrueNegative,
            Some(m) if near(m) => Verdict::Ok,
            Some(_) if self.present => Verdict::WrongPlace,
            Some(_) => Verdict::FalsePositive,
        }
    }
}

/// The outcome of one frame, as counted in the evaluation. For servoing a
/// wrong place or a false positive is worse than a miss: the console treats
/// a miss as "marker lost" and stops, but it servos towards a wrong marker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The marker found within tolerance.
    Ok,
    /// A marker in the image, none reported.
    Miss,
    /// A marker in the image, one reported elsewhere.
    WrongPlace,
    /// No marker in the image, one reported.
    FalsePositive,
    /// No marker in the image, none reported.
    TrueNegative,
}

impl Verdict {
    pub fn is_success(self) -> bool {
        matches!(self, Verdict::Ok | Verdict::TrueNegative)
    }
}

/// Frames per verdict (plus detector errors, which are failures of no kind).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    pub ok: usize,
    pub miss: usize,
    pub wrong: usize,
    pub false_pos: usize,
    pub true_neg: usize,
    pub errors: usize,
}

impl Counts {
    pub fn add(&mut self, verdict: Option<Verdict>) {
        match verdict {
            Some(Verdict::Ok) => self.ok += 1,
            Some(Verdict::Miss) => self.miss += 1,
            Some(Verdict::WrongPlace) => self.wrong += 1,
            Some(Verdict::FalsePositive) => self.false_pos += 1,
            Some(Verdict::TrueNegative) => self.true_neg += 1,
            None => self.errors += 1,
        }
    }

    pub fn n(&self) -> usize {
        self.ok + self.miss + self.wrong + self.false_pos + self.true_neg + self.errors
    }

    pub fn success_pct(&self) -> f64 {
        match self.n() {
            0 => 0.0,
            n => 100.0 * (self.ok + self.true_neg) as f64 / n as f64,
        }
    }
}

/// One labelled frame.
pub struct Sample {
    pub name: String,
    /// The subset the frame belongs to, for the per-group breakdown: the
    /// subfolder of a labelled folder (`""` at its top level), the renderer
    /// style of the synthetic set.
    pub group: String,
    pub image: Mat,
    pub truth: Truth,
}

/// One row of labels.csv: the line number (for messages), the file and the
/// marker centre (`None`: no marker in the frame).
#[derive(Debug, Clone, PartialEq)]
struct LabelRow {
    line: usize,
    file: String,
    pixel: Option<(f64, f64)>,
}

/// Reads `dir/labels.csv` and yields its images one by one.
///
/// Everything that can be checked without decoding is checked before the
/// first frame, so that a bad row does not end a long evaluation half-way:
/// the file is bounded ([`DATA_MAX_BYTES`]), a UTF-8 byte-order mark is
/// skipped, every row parses with finite, non-negative coordinates, each
/// image is listed once and exists as a regular file. A label outside its
/// image is found when the image is read. Every error is one line naming
/// `labels.csv:LINE`.
pub fn labelled_dir(dir: &Path) -> Result<impl Iterator<Item = Result<Sample>> + use<>> {
    let labels = dir.join("labels.csv");
    let at = |line: usize| format!("{}:{line}", labels.display());
    let text =
        read_bounded(&labels, DATA_MAX_BYTES).map_err(|e| anyhow!("{}: {e}", labels.display()))?;
    let rows = parse_labels(&text).map_err(|(line, e)| anyhow!("{}: {e}", at(line)))?;
    if rows.is_empty() {
        bail!("{}: no labelled frames", labels.display());
    }
    for row in &rows {
        let path = dir.join(&row.file);
        match std::fs::metadata(&path) {
            Ok(m) if m.is_file() => {}
            Ok(_) => bail!("{}: {}: not a regular file", at(row.line), path.display()),
            Err(_) => bail!("{}: {}: no such file", at(row.line), path.display()),
        }
    }
    let dir = dir.to_path_buf();
    Ok(rows.into_iter().map(move |row| {
        let path: PathBuf = dir.join(&row.file);
        let here = format!("{}:{}: {}", labels.display(), row.line, path.display());
        let image = read_image(&path).map_err(|e| anyhow!("{here}: {e}"))?;
        if let Some(p) = row.pixel {
            in_frame(p, image.cols(), image.rows()).map_err(|e| anyhow!("{here}: {e}"))?;
        }
        let group = match row.file.rsplit_once('/') {
            Some((folder, _)) => folder.to_string(),
            None => String::new(),
        };
        Ok(Sample {
            name: row.file,
            group,
            image,
            truth: Truth {
                pixel: row.pixel,
                present: row.pixel.is_some(),
                radius_px: None,
            },
        })
    }))
}

/// The rows of a labels.csv text, or the first bad line and why. The first
/// line may be a `file,...` header; blank lines are skipped.
fn parse_labels(text: &str) -> Result<Vec<LabelRow>, (usize, String)> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut rows: Vec<LabelRow> = Vec::new();
    let mut seen: HashMap<String, usize> = HashMap::new();
    for (i, line) in text.lines().enumerate() {
        let (n, line) = (i + 1, line.trim());
        if line.is_empty() || (n == 1 && line.starts_with("file")) {
            continue;
        }
        let (file, pixel) = parse_label(line).map_err(|e| (n, e))?;
        if let Some(&k) = seen.get(&file) {
            let first: &LabelRow = &rows[k];
            let why = if first.pixel == pixel {
                format!(
                    "{file} is listed again (first at line {}); list each file once",
                    first.line
                )
            } else {
                format!(
                    "{file} is labelled {} here but {} at line {}",
                    shown(pixel),
                    shown(first.pixel),
                    first.line
                )
            };
            return Err((n, why));
        }
        seen.insert(file.clone(), rows.len());
        rows.push(LabelRow {
            line: n,
            file,
            pixel,
        });
    }
    Ok(rows)
}

/// A label as written in messages (`{:?}` keeps 1e300 short, unlike `{}`).
fn shown(pixel: Option<(f64, f64)>) -> String {
    pixel.map_or("\"no marker\"".into(), |(u, v)| format!("({u:?}, {v:?})"))
}

/// One `file,u,v` row; empty u and v mean no marker. Coordinates must be
/// finite and not negative (the image spans 0 <= u < width, 0 <= v < height,
/// as `ctrvs render` writes them).
fn parse_label(line: &str) -> Result<(String, Option<(f64, f64)>), String> {
    let fields: Vec<&str> = line.split(',').map(str::trim).collect();
    let [file, u, v] = fields[..] else {
        return Err(format!("expected `file,u,v`, got {line:?}"));
    };
    if file.is_empty() {
        return Err("empty file name".into());
    }
    let coordinate = |name: &str, text: &str| -> Result<f64, String> {
        let x: f64 = text
            .parse()
            .map_err(|_| format!("bad {name} {text:?}: not a number"))?;
        if !x.is_finite() {
            return Err(format!("bad {name} {text:?}: not a finite number"));
        }
        if x < 0.0 {
            return Err(format!("bad {name} {text:?}: outside the image (negative)"));
        }
        Ok(x)
    };
    let pixel = match (u, v) {
        ("", "") => None,
        ("", _) | (_, "") => return Err("give both u and v, or neither (no marker)".into()),
        (u, v) => Some((coordinate("u", u)?, coordinate("v", v)?)),
    };
    Ok((file.to_string(), pixel))
}

/// A label inside its `width` x `height` image (0 <= u < width, 0 <= v <
/// height), or why not.
fn in_frame((u, v): (f64, f64), width: i32, height: i32) -> Result<(), String> {
    let (w, h) = (f64::from(width), f64::from(height));
    if u < w && v < h {
        Ok(())
    } else {
        Err(format!(
            "label {} is outside the {width} x {height} image",
            shown(Some((u, v)))
        ))
    }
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
                ..d.clone()
            },
        ),
        (
            "pale",
            RenderStyle {
                pallor: 0.8,
                highlights: 8,
                ..d.clone()
            },
        ),
        (
            "dark",
            RenderStyle {
                exposure: 0.35,
                ..d.clone()
            },
        ),
        (
            "overexposed",
            RenderStyle {
                exposure: 1.35,
                highlights: 8,
                ..d.clone()
            },
        ),
        (
            "no-core",
            RenderStyle {
                spot_core: false,
                ..d.clone()
            },
        ),
        (
            "big-highlights",
            RenderStyle {
                highlights: 6,
                highlight_max_radius_px: 20.0,
                blur_px: 2.0,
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
            group: (*style).to_string(),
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
    /// Frames where the detector declined to choose between candidates
    /// (they count as misses or true negatives).
    pub abstained: usize,
    /// Frames per verdict over the whole set.
    pub counts: Counts,
    /// Frames per verdict for each group (see [`Sample::group`]), in the
    /// order the groups first appear.
    pub by_group: Vec<(String, Counts)>,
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
            let (found, verdict) = match found {
                Ok(f) => {
                    let v = sample.truth.verdict(f.as_ref());
                    (f, Some(v))
                }
                Err(_) => {
                    r.errors += 1;
                    (None, None)
                }
            };
            r.abstained += usize::from(det.abstention().is_some());
            let success = verdict.is_some_and(Verdict::is_success);
            r.successes += usize::from(success);
            r.counts.add(verdict);
            let group = match r.by_group.iter().position(|(g, _)| *g == sample.group) {
                Some(k) => k,
                None => {
                    r.by_group.push((sample.group.clone(), Counts::default()));
                    r.by_group.len() - 1
                }
            };
            r.by_group[group].1.add(verdict);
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

#[cfg(test)]
mod tests {
    use super::*;

    fn first_error(text: &str) -> (usize, String) {
        parse_labels(text).expect_err("bad labels")
    }

    #[test]
    fn non_finite_and_negative_labels_name_their_line() {
        for (row, needle) in [
            ("a.png,nan,nan", "bad u \"nan\": not a finite number"),
            ("a.png,inf,-inf", "bad u \"inf\": not a finite number"),
            ("a.png,-5,-5", "bad u \"-5\": outside the image (negative)"),
            (
                "a.png,5,-0.1",
                "bad v \"-0.1\": outside the image (negative)",
            ),
            ("a.png,5,", "give both u and v"),
        ] {
            let (line, e) = first_error(&format!("file,u,v\nok.png,1,1\n{row}\n"));
            assert_eq!(line, 3, "{row}");
            assert!(e.contains(needle), "{row}: {e}");
        }
    }

    #[test]
    fn a_file_listed_twice_is_refused_and_a_conflict_says_both_labels() {
        let (line, e) = first_error("a.png,1,2\nb.png,,\na.png,3,4\n");
        assert_eq!(line, 3);
        assert_eq!(
            e,
            "a.png is labelled (3.0, 4.0) here but (1.0, 2.0) at line 1"
        );
        let (line, e) = first_error("a.png,,\na.png,1,2\n");
        assert_eq!(
            (line, e.as_str()),
            (
                2,
                "a.png is labelled (1.0, 2.0) here but \"no marker\" at line 1"
            )
        );
        let (line, e) = first_error("file,u,v\na.png,1,2\na.png,1,2\n");
        assert_eq!(line, 3);
        assert!(e.contains("listed again (first at line 2)"), "{e}");
    }

    #[test]
    fn a_byte_order_mark_is_skipped_with_the_header() {
        let rows = parse_labels("\u{feff}file,u,v\na.png,1.5,2\n").expect("labels");
        assert_eq!(
            rows,
            vec![LabelRow {
                line: 2,
                file: "a.png".into(),
                pixel: Some((1.5, 2.0))
            }]
        );
    }

    #[test]
    fn labels_must_be_inside_the_image() {
        assert!(in_frame((719.9, 575.0), 720, 576).is_ok());
        assert_eq!(
            in_frame((99999.0, 99999.0), 720, 576),
            Err("label (99999.0, 99999.0) is outside the 720 x 576 image".into())
        );
        assert!(in_frame((720.0, 10.0), 720, 576).is_err());
    }
}
